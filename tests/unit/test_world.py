"""The world and the controller together, in one process (the in-process transport)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from swarmsplit.agents import control_math as cm
from swarmsplit.agents.interface import controller_factory
from swarmsplit.agents.process import Agent
from swarmsplit.bus_schema.messages import Payload, Tx
from swarmsplit.world.links import InprocLink
from swarmsplit.world.loop import Lockstep, run
from swarmsplit.world.scenario import load_scenario
from swarmsplit.world.sim import World
from swarmsplit.world.stimulus import edge_robots, in_body_frame


def inproc_world(preset="calibrated", controller="pairing", **overrides):
    world = World(load_scenario(None, overrides))
    make = controller_factory(controller, preset)
    return world, InprocLink({i: Agent(i, make(i)) for i in range(world.n)})


def run_lockstep(world, link):
    return run(world, link, Lockstep(world.scenario.lockstep.reply_timeout_s))


def test_two_lockstep_runs_with_one_seed_are_identical_and_another_seed_differs():
    runs = []
    for seed in (5, 5, 6):
        world, link = inproc_world(**{"run.seed": seed, "run.duration_s": 8.0})
        assert run_lockstep(world, link).completed
        runs.append(world.history_pose)
    assert np.array_equal(runs[0], runs[1])
    assert not np.allclose(runs[0], runs[2])


def test_in_process_runs_are_identical_with_messages_as_bytes_or_as_objects():
    poses = []
    for wire in (True, False):
        world, link = inproc_world(**{"run.seed": 9, "run.duration_s": 45.0})
        link.wire = wire
        assert run_lockstep(world, link).completed
        poses.append(world.history_pose)
    assert np.array_equal(poses[0], poses[1])


def test_an_agent_counts_the_cpu_of_its_work_and_reports_it_per_tick():
    world, link = inproc_world(**{"run.robots": 3, "run.duration_s": 1.0})
    link.wire = True  # through Agent.handle, as an agent process does
    assert run_lockstep(world, link).completed
    agent = link.handlers[0]
    assert agent.received == world.tick and agent.work_cpu_s > 0.0
    report = agent.cpu_report(process_cpu_s=agent.work_cpu_s + 0.001)
    assert report.startswith(f"agent 0: CPU {1000 * agent.work_cpu_s + 1:.0f} ms over {world.tick} ticks: ")
    assert "us a tick decoding, stepping and encoding, 0 us publishing" in report


def test_the_paper_preset_runs_to_the_end_too():
    world, link = inproc_world("paper", **{"run.duration_s": 5.0})
    assert run_lockstep(world, link).completed
    assert np.all(np.isfinite(world.history_pose))


def test_a_silent_robot_keeps_its_command_for_the_watchdog_then_stops():
    world, link = inproc_world(**{"run.robots": 3, "run.duration_s": 2.0, "lockstep.watchdog_ticks": 3})
    del link.handlers[1]
    world._cmd[1] = (30.0, 30.0)  # it was driving straight when it went silent
    xs = []
    for _ in range(8):
        world.step(link.exchange(world.tick, world.sense_batch(), 0.1))
        xs.append(world.pose[1, 0])
    moved = np.abs(np.diff(xs))
    assert np.all(moved[:2] > 1e-4)  # ticks 2-3 of silence: still driving on the last command
    assert np.all(moved[3:] < 1e-12)  # then the motor watchdog stopped it
    assert world.counters.missed_commands == 8
    assert world.counters.missed_by_robot[1] == 8 and world.counters.watchdog_stops == 1


def test_full_loss_delivers_nothing_and_counts_every_drop():
    world, link = inproc_world(**{"run.duration_s": 1.0, "channel.loss": 1.0})
    run_lockstep(world, link)
    c = world.channel.counters
    assert c.sent > 0 and c.delivered == 0 and c.dropped == c.sent


def test_latency_delays_packets_by_whole_ticks():
    world, _ = inproc_world(**{"run.robots": 2, "init.square_m": 0.1, "channel.latency_ms": 128.0})
    got = []
    for _ in range(4):
        got.append(len(world.sense_batch().messages()[0].packets))
        world.step({})
    assert got[:2] == [0, 0] and got[2] > 0  # sent at tick 0, delivered at tick 2


def test_packets_carry_the_senders_last_broadcast():
    world, _ = inproc_world(**{"run.robots": 2, "init.square_m": 0.1})
    world.sense_batch()
    payload = Payload(c=2.0, w=0.1, a=(0.0, 1.0), bearings=((1, 0.2),), partner=1)
    world.step({0: Tx(robot_id=0, tick=0, wheel_left_rpm=0, wheel_right_rpm=0, payload=payload)})
    rx = world.sense_batch().messages()
    assert rx[1].packets[0].sender == 0 and rx[1].packets[0].payload == payload


def test_edge_rule_picks_the_robot_furthest_along_each_direction():
    xy = np.array([[0, 0], [1, 1], [1, -1], [-1, 0]], dtype=float)
    assert edge_robots(xy, np.array([[5, 5], [5, -5]], dtype=float)) == [1, 2]
    assert edge_robots(np.array([[0, 0], [1, 0]], dtype=float), np.array([[1, 0], [1, 0]], dtype=float)) == [1, 0]


def test_stimulus_is_delivered_in_the_body_frame_only_to_stimulated_robots_in_its_window():
    assert in_body_frame(np.array([5.0, 5.0]), math.pi / 4) == pytest.approx((math.sqrt(50), 0.0))
    world, _ = inproc_world(**{"run.robots": 4, "stimulus.robots": [2, 3], "stimulus.t_on": 0.1, "stimulus.t_off": 0.2})
    seen = []
    for _ in range(5):
        rx = world.sense_batch().messages()
        seen.append(sorted(r for r, m in rx.items() if m.stimulus is not None))
        world.step({})
    assert seen == [[], [], [2, 3], [2, 3], []]  # ticks 2 and 3 are t = 0.128 s and 0.192 s


def test_stimulus_in_the_flock_frame_is_turned_by_the_flock_heading_at_t_on():
    kw = {
        "run.robots": 4,
        "stimulus.robots": [2, 3],
        "stimulus.t_on": 0.1,
        "stimulus.t_off": 0.2,
        "stimulus.vectors": [[5.0, 0.0], [0.0, 5.0]],
    }
    world, _ = inproc_world(**kw, **{"stimulus.frame": "flock"})
    world.pose[:, 2] = math.pi / 2  # the flock heads along +y
    for _ in range(2):
        world.sense_batch()
        world.step({})
    world.pose[:, 2] = math.pi / 2
    rx = world.sense_batch().messages()
    assert world.stimulus_vectors == pytest.approx(np.array([[0.0, 5.0], [-5.0, 0.0]]))  # "ahead" is now +y
    assert rx[2].stimulus == pytest.approx((5.0, 0.0)) and rx[3].stimulus == pytest.approx((0.0, 5.0))
    plain, _ = inproc_world(**kw)
    for _ in range(3):
        plain.sense_batch()
        plain.step({})
    assert plain.stimulus_vectors == pytest.approx(np.array([[5.0, 0.0], [0.0, 5.0]]))


@pytest.mark.parametrize("dt", [0.032, 0.1])
def test_the_scenarios_control_period_reaches_every_equation_of_the_robots(dt):
    world, link = inproc_world(**{"run.dt": dt, "run.duration_s": 40 * dt, "channel.latency_ms": 2000 * dt})
    seen_dt, turn_rates = set(), []

    def observe(w):
        for rid, agent in link.handlers.items():
            last = agent.controller.last
            seen_dt.add(w.dt)
            # eq. 7 on odometry: the turn over the tick divided by the same dt gives back the commanded w
            turn_rates.append((last.c_own, abs(w.history_omega[w.tick - 2, rid]) if w.tick >= 2 else 0.0))

    assert run(world, link, Lockstep(1.0), observers=[observe]).completed
    assert world.t == pytest.approx(40 * dt) and seen_dt == {dt}
    assert all(c == pytest.approx(w, abs=1e-9) for c, w in turn_rates)
    fresh, arrived = World(world.scenario), []
    for _ in range(3):  # a latency of 2000 dt ms is two ticks of this dt
        msgs = fresh.sense_batch().messages()
        assert {m.dt for m in msgs.values()} == {dt}
        arrived.append(sorted({(fresh.tick, p.tick) for m in msgs.values() for p in m.packets}))
        fresh.step({})
    assert arrived == [[], [], [(2, 0)]]


def test_the_summarys_contacts_are_the_touching_pairs_a_reader_counts_in_the_trajectory(tmp_path):
    from swarmsplit.tools.experiment.launch import RunRequest
    from swarmsplit.tools.experiment.launch import run as launch
    from swarmsplit.world.kinematics import CONTACT_GAP_M, close_pairs

    # a dense start: the paper's literal preset keeps bumping robots into each other
    scenario = load_scenario(None, {"run.duration_s": 20.0, "init.square_m": 0.15, "init.min_separation_m": 0.038})
    assert (
        launch(
            RunRequest(
                scenario=scenario, preset="paper", out=tmp_path, record=False, transport="inproc", progress=False
            )
        ).exit_code
        == 0
    )
    s = json.loads((tmp_path / "summary.json").read_text())
    pose = np.load(tmp_path / "trajectory.npz")["pose"]
    contact = 2 * World(scenario).platform.body_radius_m + CONTACT_GAP_M
    before, new, pair_ticks = set(), 0, 0
    for k in range(1, len(pose)):  # every tick's end; none touch at the start (min_separation_m > 2r)
        now = set(zip(*(a.tolist() for a in close_pairs(pose[k, :, :2], contact)), strict=True))
        new, pair_ticks, before = new + len(now - before), pair_ticks + len(now), now
    assert new > 5 and (s["collisions"], s["contact_ticks"]) == (new, pair_ticks)


def test_the_scenarios_platform_reaches_the_robots_and_moves_them_as_it_says():
    over = {
        "platform.body_radius_m": 0.035,
        "platform.wheel_base_m": 0.053,
        "platform.board_range_m": 0.8,
        "init.min_separation_m": 0.08,
        "run.duration_s": 3.0,
    }
    world, link = inproc_world(**over)
    msgs = world.sense_batch().messages()
    assert {m.platform for m in msgs.values()} == {(0.035, 0.053, 0.0205)}
    assert run_lockstep(world, link).completed
    checked = 0
    for rid, agent in link.handlers.items():
        ctl = agent.controller
        assert ctl.platform == (0.035, 0.053, 0.0205)
        # eq. 17-18 with the wheel base it was sent: the world's kinematics turn its wheel command back into the
        # very w it decided (with another wheel base the two would differ by their ratio)
        wl, wr = cm.wheel_rpm(ctl.last.v, ctl.last.w, 0.053, 0.0205)
        if max(abs(wl), abs(wr)) < 60.0:  # not clipped by the motors
            assert world.history_omega[world.tick - 1, rid] == pytest.approx(ctl.last.w, rel=1e-9, abs=1e-12)
            checked += 1
    assert checked >= 5
    pairs = world._close_pairs(0.8)
    assert len(pairs[0]) > 0 and world.history_labels[-1].max() == 0  # at 0.8 m the flock is one group


def test_a_start_closer_than_two_bodies_is_refused_naming_the_field():
    from swarmsplit.runtime.typed_toml import ConfigError

    with pytest.raises(ConfigError, match=r"init\.min_separation_m: 0\.045 m is not above two body radii"):
        load_scenario(None, {"platform.body_radius_m": 0.035})
    with pytest.raises(ConfigError, match=r"rab\.range_offset_m: removed"):
        load_scenario(None, {"rab.range_offset_m": 0.07})


def test_groups_are_made_at_the_controllers_r_not_at_the_boards_reach(tmp_path):
    from swarmsplit.tools.experiment.launch import RunRequest
    from swarmsplit.tools.experiment.launch import run as launch
    from swarmsplit.world.metrics import group_labels

    sc = load_scenario("real_board", {"run.duration_s": 3.0, "init.square_m": 1.5})
    assert sc.platform.board_range_m == 0.8  # the board reaches twice the paper's R
    r = launch(RunRequest(scenario=sc, preset="paper", out=tmp_path, record=False, transport="inproc", progress=False))
    assert r.summary.group_radius_m == 0.4
    traj = np.load(tmp_path / "trajectory.npz")
    for k in (0, len(traj["labels"]) - 1):
        xy = traj["pose"][k, :, :2]
        assert traj["labels"][k].tolist() == group_labels(xy, 0.4).tolist()
    assert any(
        group_labels(traj["pose"][k, :, :2], 0.4).tolist() != group_labels(traj["pose"][k, :, :2], 0.8).tolist()
        for k in range(len(traj["labels"]))
    )
