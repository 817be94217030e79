"""The world and the controller together, in one process (the in-process transport)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents import control_math as cm
from agents.config import ControllerConfig, load_preset
from agents.controller import Controller, _relative_intensity
from agents.process import Agent
from bus_schema.messages import Packet, Payload, Rx, Tx
from bus_schema.toml_schema import ConfigError
from world.links import InprocLink
from world.lockstep import run_lockstep
from world.metrics import evaluate_split
from world.scenario import load_scenario
from world.sim import World
from world.stimulus import edge_robots, in_body_frame


def inproc_world(preset="calibrated", **overrides):
    sc = load_scenario(None, overrides)
    cfg = load_preset(preset)
    world = World(sc)
    return world, InprocLink({i: Agent(i, Controller(i, cfg)) for i in range(world.n)})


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
        sc = load_scenario(None, {"run.seed": 9, "run.duration_s": 45.0})
        cfg = load_preset("calibrated")
        world = World(sc)
        link = InprocLink({i: Agent(i, Controller(i, cfg)) for i in range(world.n)}, wire=wire)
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
        rx = world.sense()
        world.step(_replies(link, world, rx))
        xs.append(world.pose[1, 0])
    moved = np.abs(np.diff(xs))
    assert np.all(moved[:2] > 1e-4)  # ticks 2-3 of silence: still driving on the last command
    assert np.all(moved[3:] < 1e-12)  # then the motor watchdog stopped it
    assert world.counters.missed_commands == 8
    assert world.counters.missed_by_robot[1] == 8 and world.counters.watchdog_stops == 1


def _replies(link, world, rx):
    return link.exchange(world.tick, rx, 0.1)


def test_full_loss_delivers_nothing_and_counts_every_drop():
    world, link = inproc_world(**{"run.duration_s": 1.0, "channel.loss": 1.0})
    run_lockstep(world, link)
    c = world.channel.counters
    assert c.sent > 0 and c.delivered == 0 and c.dropped == c.sent


def test_latency_delays_packets_by_whole_ticks():
    world, _ = inproc_world(**{"run.robots": 2, "init.square_m": 0.1, "channel.latency_ms": 128.0})
    got = []
    for _ in range(4):
        got.append(len(world.sense()[0].packets))
        world.step({})
    assert got[:2] == [0, 0] and got[2] > 0  # sent at tick 0, delivered at tick 2


def test_packets_carry_the_senders_last_broadcast():
    world, _ = inproc_world(**{"run.robots": 2, "init.square_m": 0.1})
    world.sense()
    payload = Payload(c=2.0, w=0.1, a=(0.0, 1.0), bearings=((1, 0.2),), partner=1)
    world.step({0: Tx(robot_id=0, tick=0, wheel_left_rpm=0, wheel_right_rpm=0, payload=payload)})
    rx = world.sense()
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
        rx = world.sense()
        seen.append(sorted(r for r, m in rx.items() if m.stimulus is not None))
        world.step({})
    assert seen == [[], [], [2, 3], [2, 3], []]  # ticks 2 and 3 are t = 0.128 s and 0.192 s


def test_stimulus_in_the_flock_frame_is_turned_by_the_flock_heading_at_t_on():
    kw = {"run.robots": 4, "stimulus.robots": [2, 3], "stimulus.t_on": 0.1, "stimulus.t_off": 0.2,
          "stimulus.vectors": [[5.0, 0.0], [0.0, 5.0]]}  # fmt: skip
    world, _ = inproc_world(**kw, **{"stimulus.frame": "flock"})
    world.pose[:, 2] = math.pi / 2  # the flock heads along +y
    for _ in range(2):
        world.sense()
        world.step({})
    world.pose[:, 2] = math.pi / 2
    rx = world.sense()
    assert world.stimulus_vectors == pytest.approx(np.array([[0.0, 5.0], [-5.0, 0.0]]))  # "ahead" is now +y
    assert rx[2].stimulus == pytest.approx((5.0, 0.0)) and rx[3].stimulus == pytest.approx((0.0, 5.0))
    plain, _ = inproc_world(**kw)
    for _ in range(3):
        plain.sense()
        plain.step({})
    assert plain.stimulus_vectors == pytest.approx(np.array([[5.0, 0.0], [0.0, 5.0]]))


def test_the_controller_turns_a_stimulated_robot_towards_the_stimulus():
    ctl = Controller(0, load_preset("calibrated"))
    tx = ctl.step(Rx(robot_id=0, tick=0, t=0.0, odometry=(0.0, 0.0), stimulus=(0.0, 5.0)))
    assert tx.wheel_right_rpm > tx.wheel_left_rpm  # stimulus on the left: turn left
    assert ctl.last.w == pytest.approx(ctl.config.motion.w_max)


def _packet(sender, c, bearing_of_me, a=(1.0, 0.0), partner=-1, tick=0):
    return Packet(
        sender=sender,
        range_m=0.1,
        bearing=0.5,
        tick=tick,
        payload=Payload(c=c, a=a, bearings=((0, bearing_of_me),), partner=partner),
    )


BROADCAST = {"pairing.intensity_source": "broadcast", "pairing.require_more_excited": True, "pairing.c_star": 3.0,
             "pairing.score": "intensity", "pairing.threshold_on": "intensity", "pairing.sticky_s": 20.0}  # fmt: skip


def test_the_controller_pairs_with_the_most_excited_neighbour_and_sticks_to_it():
    ctl = Controller(0, load_preset("calibrated", BROADCAST))  # c* = 3, sticky 20 s, more-excited, avoid mutual
    rx = Rx(robot_id=0, tick=0, t=0.0, odometry=(0.0, 0.0), packets=(_packet(1, 4.0, 2.0), _packet(2, 5.0, 2.0)))
    assert ctl.step(rx).payload.partner == 2
    calm = (_packet(1, 4.0, 2.0, tick=1), _packet(2, 0.0, 2.0, tick=1))
    assert ctl.step(Rx(robot_id=0, tick=1, t=0.064, odometry=(0.0, 0.0), packets=calm)).payload.partner == 2
    later = tuple(_packet(p.sender, p.payload.c, 2.0, tick=2) for p in calm)
    assert ctl.step(Rx(robot_id=0, tick=2, t=25.0, odometry=(0.0, 0.0), packets=later)).payload.partner == 1


def test_nearest_scoring_pairs_with_the_closest_excited_neighbour():
    ctl = Controller(0, load_preset("calibrated", BROADCAST | {"pairing.score": "nearest"}))
    near = Packet(sender=1, range_m=0.05, bearing=0.5, tick=0, payload=Payload(c=4.0, bearings=((0, 2.0),)))
    far = Packet(sender=2, range_m=0.3, bearing=0.5, tick=0, payload=Payload(c=9.0, bearings=((0, 2.0),)))
    calm = Packet(sender=3, range_m=0.02, bearing=0.5, tick=0, payload=Payload(c=0.5, bearings=((0, 2.0),)))
    rx = Rx(robot_id=0, tick=0, t=0.0, odometry=(0.0, 0.0), packets=(near, far, calm))
    assert ctl.step(rx).payload.partner == 1  # 3 is nearer but below c*; 2 is more excited but further
    with pytest.raises(ConfigError, match=r"pairing\.score"):
        load_preset("calibrated", {"pairing.score": "nearest", "pairing.threshold_on": "score"})


def test_a_stimulated_robot_that_leads_follows_no_one_while_it_senses_the_stimulus():
    ctl = Controller(0, load_preset("calibrated", BROADCAST | {"pairing.stimulated_leads": True}))
    rx = Rx(robot_id=0, tick=0, t=0.0, odometry=(0.0, 0.0), packets=(_packet(1, 5.0, 2.0),), stimulus=(0.0, 5.0))
    assert ctl.step(rx).payload.partner == -1 and ctl.last.d == (0.0, 0.0)
    after = Rx(robot_id=0, tick=1, t=0.064, odometry=(0.0, 0.0), packets=(_packet(1, 5.0, 2.0, tick=1),))
    assert ctl.step(after).payload.partner == 1  # the stimulus is gone: it pairs again


def test_exclusive_pairing_skips_a_leader_that_another_neighbour_follows():
    ctl = Controller(5, load_preset("calibrated", BROADCAST | {"pairing.exclusive": True}))

    def pk(sender, c, partner, tick=0):
        pl = Payload(c=c, bearings=((5, 2.0),), partner=partner)
        return Packet(sender=sender, range_m=0.1, bearing=0.5, tick=tick, payload=pl)

    rx = Rx(robot_id=5, tick=0, t=0.0, odometry=(0.0, 0.0), packets=(pk(1, 9.0, -1), pk(2, 4.0, -1), pk(7, 0.0, 1)))
    assert ctl.step(rx).payload.partner == 2  # 1 is the most excited, but 7 already follows it
    both = (pk(1, 9.0, -1, 1), pk(2, 4.0, -1, 1), pk(3, 0.0, 2, 1))
    nxt = Rx(robot_id=5, tick=1, t=0.064, odometry=(0.0, 0.0), packets=both)
    # 3 (a lower id) took 2 at the same time: 5 lets it go; 1 is still followed by 7 (remembered from tick 0)
    assert ctl.step(nxt).payload.partner == -1


def test_a_sticky_grace_period_lets_a_new_pairing_change_before_it_holds():
    cfg = BROADCAST | {"pairing.sticky_grace_s": 0.5}
    ctl = Controller(0, load_preset("calibrated", cfg))
    first = Rx(robot_id=0, tick=0, t=0.0, odometry=(0.0, 0.0), packets=(_packet(1, 4.0, 2.0), _packet(2, 3.5, 2.0)))
    assert ctl.step(first).payload.partner == 1
    swap = (_packet(1, 3.5, 2.0, tick=1), _packet(2, 4.0, 2.0, tick=1))
    assert ctl.step(Rx(robot_id=0, tick=1, t=0.1, odometry=(0.0, 0.0), packets=swap)).payload.partner == 2
    back = (_packet(1, 4.0, 2.0, tick=2), _packet(2, 3.5, 2.0, tick=2))
    assert ctl.step(Rx(robot_id=0, tick=2, t=0.7, odometry=(0.0, 0.0), packets=back)).payload.partner == 2  # held


def test_a_lost_leader_is_followed_on_its_last_seen_direction_within_the_hold():
    ctl = Controller(0, load_preset("calibrated", BROADCAST | {"pairing.keep_lost_leader": True}))
    seen = Rx(robot_id=0, tick=0, t=0.0, odometry=(0.0, 0.0), packets=(_packet(1, 5.0, 2.0, a=(0.0, 1.0)),))
    assert ctl.step(seen).payload.partner == 1
    d_seen = ctl.last.d
    gone = Rx(robot_id=0, tick=20, t=1.3, odometry=(0.0, 0.1), packets=())  # out of range; I turned by 0.1 rad
    assert ctl.step(gone).payload.partner == 1
    assert ctl.last.d == pytest.approx(cm.rotate(d_seen, -0.1))
    late = Rx(robot_id=0, tick=400, t=25.6, odometry=(0.0, 0.0), packets=())  # the 20 s hold is over
    assert ctl.step(late).payload.partner == -1


def test_a_sticky_pairing_yields_only_to_a_score_the_factor_times_the_leaders():
    cfg = BROADCAST | {"pairing.sticky_yields": True, "pairing.sticky_yield_factor": 2.0}
    ctl = Controller(0, load_preset("calibrated", cfg))
    assert (
        ctl.step(Rx(robot_id=0, tick=0, t=0.0, odometry=(0.0, 0.0), packets=(_packet(1, 4.0, 2.0),))).payload.partner
        == 1
    )
    weak = (_packet(1, 4.0, 2.0, tick=1), _packet(2, 7.0, 2.0, tick=1))  # 7 < 2 x 4: keep 1
    assert ctl.step(Rx(robot_id=0, tick=1, t=0.064, odometry=(0.0, 0.0), packets=weak)).payload.partner == 1
    strong = (_packet(1, 4.0, 2.0, tick=2), _packet(2, 9.0, 2.0, tick=2))  # 9 > 2 x 4: yield to 2
    assert ctl.step(Rx(robot_id=0, tick=2, t=0.128, odometry=(0.0, 0.0), packets=strong)).payload.partner == 2


def test_the_controller_never_pairs_with_a_neighbour_that_follows_it():
    ctl = Controller(0, load_preset("calibrated", BROADCAST))
    rx = Rx(robot_id=0, tick=0, t=0.0, odometry=(0.0, 0.0), packets=(_packet(1, 5.0, 2.0, partner=0),))
    assert ctl.step(rx).payload.partner == -1


def test_the_controller_broadcasts_the_bearings_it_received():
    ctl = Controller(0, load_preset("paper"))
    tx = ctl.step(Rx(robot_id=0, tick=0, t=0.0, odometry=(0.0, 0.0), packets=(_packet(4, 0.0, 1.0),)))
    assert tx.payload.bearings == ((4, 0.5),)


def test_bad_configuration_is_rejected_naming_the_field():
    with pytest.raises(ConfigError, match=r"run\.robots"):
        load_scenario(None, {"run.robots": 0})
    with pytest.raises(ConfigError, match=r"channel\.loss"):
        load_scenario(None, {"channel.loss": 1.5})
    with pytest.raises(ConfigError, match="chanel"):
        load_scenario(None, {"chanel.loss": 0.1})
    with pytest.raises(ConfigError, match=r"stimulus\.robots"):
        load_scenario(None, {"stimulus.robots": [0, 99]})
    with pytest.raises(ConfigError, match=r"stimulus\.t_off"):
        load_scenario(None, {"stimulus.t_off": 1.0})
    with pytest.raises(ConfigError, match=r"pairing\.term"):
        load_preset("paper", {"pairing.term": "hug"})
    with pytest.raises(ConfigError, match="not one of"):
        load_preset("nonexistent")
    assert isinstance(load_preset("paper"), ControllerConfig)


def test_scenario_files_are_validated_with_the_file_named(tmp_path):
    bad = tmp_path / "s.toml"
    bad.write_text("[run]\nrobots = 'ten'\n")
    with pytest.raises(ConfigError, match=r"s\.toml: run\.robots"):
        load_scenario(bad)
    bad.write_text("[run\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_scenario(bad)


def test_relative_intensity_is_the_rate_of_change_of_the_measured_relative_heading():
    cfg = load_preset(
        "calibrated",
        {"pairing.intensity_source": "relative", "pairing.relative_window_ticks": 2, "pairing.c_star": 1.0,
         "pairing.require_more_excited": False, "pairing.threshold_on": "intensity", "pairing.sticky_s": 0.0},
    )  # fmt: skip
    ctl = Controller(0, cfg)
    dt = cfg.perception.dt
    # neighbour 1 turns at 3 rad/s (its bearing of me changes), neighbour 2 holds its heading
    for k in range(4):
        packets = (
            _packet(1, 0.0, 2.0 - 3.0 * dt * k, tick=k),
            _packet(2, 0.0, 2.0, tick=k),
        )
        tx = ctl.step(Rx(robot_id=0, tick=k, t=k * dt, odometry=(0.0, 0.0), packets=packets))
    assert _relative_intensity(ctl._neighbours[1].phi_history, dt) == pytest.approx(3.0)
    assert _relative_intensity(ctl._neighbours[2].phi_history, dt) == pytest.approx(0.0)
    assert tx.payload.partner == 1


def test_inverse_range_alignment_follows_the_nearer_of_two_opposite_neighbours():
    def pk(sender, range_m, phi):  # a neighbour whose relative heading (eq. 3) is phi
        pl = Payload(bearings=((0, 0.5 - phi + math.pi),))
        return Packet(sender=sender, range_m=range_m, bearing=0.5, tick=0, payload=pl)

    rx = Rx(
        robot_id=0, tick=0, t=0.0, odometry=(0.0, 0.0), packets=(pk(1, 0.05, math.pi / 2), pk(2, 0.3, -math.pi / 2))
    )
    for weight, want in (("equal", (0.0, 0.0)), ("inverse_range", (0.0, 1.0))):
        ctl = Controller(0, load_preset("calibrated", {"perception.alignment_weight": weight}))
        ctl.step(rx)
        assert ctl.last.h == pytest.approx(want, abs=1e-9)
    with pytest.raises(ConfigError, match=r"perception\.alignment_weight"):
        load_preset("calibrated", {"perception.alignment_weight": "by_range"})


def _rx(tick, *packets):
    return Rx(robot_id=0, tick=tick, t=tick * 0.064, odometry=(0.0, 0.0), packets=packets)


def test_a_leader_picked_below_sticky_min_c_is_not_held():
    held = Controller(0, load_preset("calibrated", BROADCAST))  # c* = 3, sticky 20 s
    loose = Controller(0, load_preset("calibrated", BROADCAST | {"pairing.sticky_min_c": 5.0}))
    for ctl in (held, loose):
        assert ctl.step(_rx(0, _packet(1, 4.0, 2.0), _packet(2, 0.0, 2.0))).payload.partner == 1
    later = (_packet(1, 3.5, 2.0, tick=1), _packet(2, 4.5, 2.0, tick=1))  # 2 is now the more excited
    assert held.step(_rx(1, *later)).payload.partner == 1  # held: picked with c = 4
    assert loose.step(_rx(1, *later)).payload.partner == 2  # 4 < 5: not held, re-picked freely
    # 2 was picked with c = 4.5 < 5: still free, so a calmer 2 gives way to an excited 1
    assert loose.step(_rx(2, _packet(1, 4.0, 2.0, tick=2), _packet(2, 3.2, 2.0, tick=2))).payload.partner == 1
    # picked again with c >= 5: now the hold starts, and a more excited neighbour does not take it
    assert loose.step(_rx(3, _packet(1, 6.0, 2.0, tick=3), _packet(2, 3.2, 2.0, tick=3))).payload.partner == 1
    assert loose.step(_rx(4, _packet(1, 3.1, 2.0, tick=4), _packet(2, 9.0, 2.0, tick=4))).payload.partner == 1


def test_a_sticky_pairing_yields_to_a_neighbour_excited_above_sticky_yield_c_once_if_asked():
    over = BROADCAST | {"pairing.sticky_yield_c": 6.0}
    every = Controller(0, load_preset("calibrated", over))
    once = Controller(0, load_preset("calibrated", over | {"pairing.sticky_yield_once": True}))
    for ctl in (every, once):
        assert ctl.step(_rx(0, _packet(1, 4.0, 2.0))).payload.partner == 1
        # 2 at 5.5 is more excited but under 6: the hold keeps 1
        assert ctl.step(_rx(1, _packet(1, 3.5, 2.0, tick=1), _packet(2, 5.5, 2.0, tick=1))).payload.partner == 1
        assert ctl.step(_rx(2, _packet(1, 3.5, 2.0, tick=2), _packet(2, 7.0, 2.0, tick=2))).payload.partner == 2
    third = (_packet(1, 3.5, 2.0, tick=3), _packet(2, 3.5, 2.0, tick=3), _packet(3, 8.0, 2.0, tick=3))
    assert every.step(_rx(3, *third)).payload.partner == 3
    assert once.step(_rx(3, *third)).payload.partner == 2  # it yielded once in this hold: no more


def test_a_repairing_call_is_flooded_and_drops_the_sticky_hold_once():
    def pk(sender, c, tick, epoch=0):
        return Packet(sender=sender, range_m=0.1, bearing=0.5, tick=tick,
                      payload=Payload(c=c, bearings=((0, 2.0),), epoch=epoch))  # fmt: skip

    plain = Controller(0, load_preset("calibrated", BROADCAST))
    call = Controller(0, load_preset("calibrated", BROADCAST | {"pairing.repair_on_onset": True}))
    for ctl in (plain, call):
        assert ctl.step(_rx(0, pk(1, 4.0, 0), pk(2, 0.0, 0))).payload.partner == 1  # held from now on
    heard = _rx(1, pk(1, 3.2, 1), pk(2, 6.0, 1, epoch=1))  # 2 relays a call; it is now the more excited
    assert plain.step(heard).payload.partner == 1  # no re-pairing: the hold keeps 1
    out = call.step(heard).payload
    assert out.partner == 2 and out.epoch == 1  # re-picked at once, and relays the call
    again = _rx(2, pk(1, 9.0, 2, epoch=1), pk(2, 6.0, 2, epoch=1))
    assert call.step(again).payload.partner == 2  # the same epoch again: no second re-pick, 2 is held


def test_sensing_the_stimulus_calls_a_repairing_and_the_delay_postpones_the_re_pick():
    over = BROADCAST | {"pairing.repair_on_onset": True, "pairing.repair_delay_s": 0.1}
    ctl = Controller(0, load_preset("calibrated", over))

    def step(tick, c1, c2, stimulus=None):
        pks = (_packet(1, c1, 2.0, tick=tick), _packet(2, c2, 2.0, tick=tick))
        rx = Rx(robot_id=0, tick=tick, t=tick * 0.064, odometry=(0.0, 0.0), packets=pks, stimulus=stimulus)
        return ctl.step(rx).payload

    assert step(0, 4.0, 0.0).partner == 1
    first = step(1, 3.2, 6.0, stimulus=(5.0, 0.0))  # the onset: epoch 1, re-pick due 0.1 s later
    assert first.epoch == 1 and first.partner == 1
    assert step(2, 3.2, 6.0, stimulus=(5.0, 0.0)).partner == 1  # t = 0.128 < 0.064 + 0.1: still held
    third = step(3, 3.2, 6.0, stimulus=(5.0, 0.0))  # t = 0.192: re-picked; still sensing: no new call
    assert third.partner == 2 and third.epoch == 1
    step(4, 3.2, 6.0)
    assert step(5, 3.2, 6.0, stimulus=(5.0, 0.0)).epoch == 2  # a new onset: a new call


def test_the_repair_spread_gives_each_robot_its_own_fixed_offset():
    over = BROADCAST | {"pairing.repair_on_onset": True, "pairing.repair_spread_s": 1.0}

    def pk(sender, c, tick, epoch=0):
        return Packet(sender=sender, range_m=0.1, bearing=0.5, tick=tick,
                      payload=Payload(c=c, bearings=((0, 2.0), (1, 2.0)), epoch=epoch))  # fmt: skip

    switched_at = {}
    for me, first, other in ((0, 2, 3), (1, 2, 3)):
        ctl = Controller(me, load_preset("calibrated", over))
        ctl.step(Rx(robot_id=me, tick=0, t=0.0, odometry=(0.0, 0.0), packets=(pk(first, 4.0, 0), pk(other, 0.0, 0))))
        for k in range(1, 20):  # the call is heard at tick 1; `other` is the more excited from then on
            rx = Rx(robot_id=me, tick=k, t=k * 0.064, odometry=(0.0, 0.0),
                    packets=(pk(first, 3.2, k, epoch=1), pk(other, 6.0, k, epoch=1)))  # fmt: skip
            if ctl.step(rx).payload.partner == other:
                switched_at[me] = k
                break
    # robot 0's offset is 0: it re-picks on hearing the call; robot 1's is frac(0.618) s later
    assert switched_at[0] == 1 and switched_at[1] == 1 + math.ceil(0.6180339887 / 0.064 - 1e-9)


def test_a_robot_that_announces_the_stimulus_broadcasts_it_and_is_followed_though_it_does_not_turn():
    from agents.controller import ANNOUNCED_C

    on = {"pairing.announce_stimulus": True}
    sensing = Controller(3, load_preset("calibrated", on))
    assert (
        sensing.step(Rx(robot_id=3, tick=0, t=0.0, odometry=(0.0, 0.0), stimulus=(5.0, 5.0))).payload.c == ANNOUNCED_C
    )
    assert sensing.step(Rx(robot_id=3, tick=1, t=0.064, odometry=(0.0, 0.0))).payload.c == 0.0  # stimulus gone
    plain = Controller(3, load_preset("calibrated"))
    assert plain.step(Rx(robot_id=3, tick=0, t=0.0, odometry=(0.0, 0.0), stimulus=(5.0, 5.0))).payload.c < 1.0

    def partner(ctl, ticks=5):  # neighbours 1 and 2 hold their relative headings: measured c_j = 0 for both
        for k in range(ticks):
            pks = (_packet(1, 0.0, 2.0, tick=k), _packet(2, ANNOUNCED_C, 2.0, tick=k))
            out = ctl.step(Rx(robot_id=0, tick=k, t=k * 0.064, odometry=(0.0, 0.0), packets=pks)).payload
        return out.partner

    assert partner(Controller(0, load_preset("calibrated"))) == -1  # calibrated reads c_j from relative headings
    assert partner(Controller(0, load_preset("calibrated", on))) == 2


def test_an_announcer_no_one_follows_calls_louder_until_one_does():
    from agents.controller import ANNOUNCED_C, MAX_RECRUIT

    ctl = Controller(3, load_preset("announced", {"pairing.announce_recruit": 2.0}))

    def c_sent(tick, *packets, stimulus=(5.0, 5.0)):
        rx = Rx(robot_id=3, tick=tick, t=tick * 0.064, odometry=(0.0, 0.0), packets=packets, stimulus=stimulus)
        return ctl.step(rx).payload.c

    assert [c_sent(k, _packet(1, 0.0, 2.0, tick=k)) for k in range(3)] == [2 * ANNOUNCED_C, 4 * ANNOUNCED_C, 8000.0]
    assert c_sent(3, _packet(1, 0.0, 2.0, partner=3, tick=3)) == ANNOUNCED_C  # 1 follows me: back to 1000
    assert c_sent(4, _packet(1, 0.0, 2.0, partner=3, tick=4)) == ANNOUNCED_C
    assert max(c_sent(k, _packet(1, 0.0, 2.0, tick=k)) for k in range(5, 40)) == MAX_RECRUIT * ANNOUNCED_C
    assert c_sent(40, stimulus=None) < 1.0 and c_sent(41) == 2 * ANNOUNCED_C  # the stimulus gone: it starts over
    plain = Controller(3, load_preset("announced", {"pairing.announce_recruit": 1.0}))  # off: it stays 1000
    for k in range(5):
        rx = Rx(robot_id=3, tick=k, t=k * 0.064, odometry=(0.0, 0.0), stimulus=(5.0, 5.0))
        assert plain.step(rx).payload.c == ANNOUNCED_C


def test_a_hold_yields_to_a_raised_announcement_unless_that_leaves_its_announcing_leader_alone():
    from agents.controller import ANNOUNCED_C

    def leader_after(raised_c, others_follow_1, recruit=1.5):
        ctl = Controller(0, load_preset("announced", {"pairing.announce_recruit": recruit}))
        first = _rx(0, _packet(1, ANNOUNCED_C, 2.0), _packet(2, ANNOUNCED_C, 2.0))
        assert ctl.step(first).payload.partner == 1  # a tie: the lower id, held from now on (sticky 20 s)
        follower = (_packet(4, 0.0, 2.0, partner=1 if others_follow_1 else -1, tick=1),)
        rx = _rx(1, _packet(1, ANNOUNCED_C, 2.0, tick=1), _packet(2, raised_c, 2.0, tick=1), *follower)
        return ctl.step(rx).payload.partner

    assert leader_after(1.5 * ANNOUNCED_C, others_follow_1=True) == 2  # 1 keeps robot 4: I go to the lonely 2
    assert leader_after(1.5 * ANNOUNCED_C, others_follow_1=False) == 1  # I am 1's only follower: I stay
    assert leader_after(ANNOUNCED_C, others_follow_1=True) == 1  # not raised: the hold holds
    assert leader_after(1.5 * ANNOUNCED_C, others_follow_1=True, recruit=1.0) == 1  # option off: the hold holds


def test_announce_recruit_without_the_announcement_is_refused_by_name():
    with pytest.raises(ConfigError, match=r"pairing\.announce_recruit"):
        load_preset("calibrated", {"pairing.announce_recruit": 1.2})
    with pytest.raises(ConfigError, match=r"pairing\.announce_recruit"):
        load_preset("announced", {"pairing.announce_recruit": 0.5})


def test_the_announced_preset_is_calibrated_plus_the_announcement_and_splits_where_calibrated_does_not():
    import dataclasses

    def flat(cfg):
        return {f"{sec}.{k}": v for sec in ("weights", "force", "pairing", "motion", "perception")
                for k, v in dataclasses.asdict(getattr(cfg, sec)).items()}  # fmt: skip

    cal, ann = flat(load_preset("calibrated")), flat(load_preset("announced"))
    assert {k: ann[k] for k in ann if ann[k] != cal[k]} == {
        "weights.alpha": 8.0, "pairing.announce_stimulus": True, "pairing.stimulated_leads": True,
        "pairing.announce_recruit": 1.2,
    }  # fmt: skip
    splits = {}
    for preset in ("calibrated", "announced"):  # seed 12: a lone stimulated robot with calibrated
        world, link = inproc_world(preset, **{"run.seed": 12})
        assert run_lockstep(world, link).completed
        splits[preset] = evaluate_split(
            labels=world.history_labels, theta=world.history_pose[:, :, 2], omega=world.history_omega, dt=world.dt,
            t_on=world.scenario.stimulus.t_on, stimulated=world.stimulated, directions=2,
        ).split  # fmt: skip
    assert splits == {"calibrated": False, "announced": True}


def test_a_preset_file_can_start_from_a_named_preset_and_a_bad_base_is_named(tmp_path):
    mine = tmp_path / "mine.toml"
    mine.write_text('base = "calibrated"\nname = "mine"\n[motion]\nv_max = 0.02\n')
    cfg, cal = load_preset(str(mine)), load_preset("calibrated")
    assert cfg.name == "mine" and cfg.motion.v_max == 0.02
    assert cfg.pairing == cal.pairing and cfg.weights == cal.weights and cfg.motion.k_w == cal.motion.k_w
    for base in ('"nonexistent"', "3", '"' + str(mine) + '"'):
        mine.write_text(f"base = {base}\n")
        with pytest.raises(ConfigError, match=r"mine\.toml: base: expected a preset name"):
            load_preset(str(mine))
    mine.write_text('base = "calibrated"\n[motion]\nv_max = "fast"\n')
    with pytest.raises(ConfigError, match=r"mine\.toml: motion\.v_max"):
        load_preset(str(mine))
