"""The controller's pipeline, stage by stage: perception, the choice of a leader, the announcement, the whole
step, and the plug-in interface."""

from __future__ import annotations

import math
import sys

import pytest

from swarmsplit.agents import control_math as cm
from swarmsplit.agents.config import load_preset
from swarmsplit.agents.controller import PairingController
from swarmsplit.agents.flocking import FlockingController
from swarmsplit.agents.interface import controller_class, controller_factory
from swarmsplit.agents.pairing import ANNOUNCED_C, MAX_RECRUIT, Announcement, LeaderChoice
from swarmsplit.agents.perception import NeighbourTable, Seen, relative_intensity
from swarmsplit.bus_schema.messages import Packet, Payload, Rx
from swarmsplit.runtime.typed_toml import ConfigError
from swarmsplit.world.scenario import load_scenario

PLATFORM = load_scenario(None).platform.for_robots  # the paper's robot, as the world sends it

DT = 0.064


def _packet(sender, c, bearing_of_me, a=(1.0, 0.0), partner=-1, tick=0, range_m=0.1):
    return Packet(
        sender=sender,
        range_m=range_m,
        bearing=0.5,
        tick=tick,
        payload=Payload(c=c, a=a, bearings=((0, bearing_of_me),), partner=partner),
    )


def _rx(tick, *packets, robot_id=0, stimulus=None, dt=DT, odometry=(0.0, 0.0)):
    return Rx(
        robot_id=robot_id,
        tick=tick,
        t=tick * dt,
        dt=dt,
        platform=PLATFORM,
        odometry=odometry,
        packets=packets,
        stimulus=stimulus,
    )


BROADCAST = {
    "pairing.intensity_source": "broadcast",
    "pairing.c_star": 3.0,
    "pairing.score": "intensity",
    "pairing.sticky_s": 20.0,
}


# ------------------------------------------------------------------ perception


def test_the_table_keeps_the_newest_packet_of_each_neighbour_and_forgets_it_after_its_memory():
    table = NeighbourTable(0, memory_ticks=2, intensity_source="broadcast", window_ticks=3)
    assert [n.id for n in table.update(_rx(0, _packet(1, 1.0, 2.0), _packet(2, 2.0, 2.0)))] == [1, 2]
    late = _packet(1, 9.0, 2.0, tick=0)  # no newer than the packet kept: ignored, and it does not refresh 1
    seen = table.update(_rx(1, late, _packet(2, 5.0, 2.0, tick=1)))
    assert [(n.id, n.c) for n in seen] == [(1, 1.0), (2, 5.0)]
    assert [n.id for n in table.update(_rx(2, _packet(2, 5.0, 2.0, tick=2)))] == [1, 2]  # 1 heard 2 ticks ago
    assert [n.id for n in table.update(_rx(3, _packet(2, 5.0, 2.0, tick=3)))] == [2]  # 3 ticks: forgotten


def test_a_neighbour_is_one_whose_range_estimate_is_within_r_and_one_beyond_keeps_its_history():
    table = NeighbourTable(0, memory_ticks=0, intensity_source="relative", window_ticks=2, radius_m=0.4)
    for k, r in enumerate((0.3, 0.45, 0.35)):  # robot 1 reads beyond R at tick 1: not my neighbour then
        seen = table.update(_rx(k, _packet(1, 0.0, 2.0 - 0.3 * k, tick=k, range_m=r), _packet(2, 0.0, 2.0, tick=k)))
        assert [n.id for n in seen] == ([1, 2] if r <= 0.4 else [2])
    assert seen[0].c == pytest.approx(0.3 / DT)  # its relative heading was followed through tick 1
    config = load_preset("paper")
    assert config.perception.neighborhood_m == 0.4  # Table 1's R
    robot = PairingController(0, config)
    robot.step(_rx(0, _packet(1, 0.0, 2.0, range_m=0.41)))
    assert robot.last.seen == []  # heard, but beyond R


def test_a_neighbour_that_reported_no_bearing_of_me_has_no_relative_heading():
    table = NeighbourTable(0, memory_ticks=0, intensity_source="relative", window_ticks=3)
    deaf = Packet(sender=4, range_m=0.2, bearing=1.0, tick=0, payload=Payload(bearings=((9, 0.3),)))
    (n,) = table.update(_rx(0, deaf))
    assert n.phi is None and n.c == 0.0 and n.range_m == 0.2


@pytest.mark.parametrize("dt", [0.032, 0.064, 0.1])
def test_relative_intensity_is_the_rate_of_change_of_the_measured_relative_heading_at_any_control_period(dt):
    table = NeighbourTable(0, memory_ticks=0, intensity_source="relative", window_ticks=2)
    for k in range(4):  # neighbour 1 turns at 3 rad/s (its bearing of me changes), neighbour 2 holds its heading
        seen = table.update(_rx(k, _packet(1, 0.0, 2.0 - 3.0 * dt * k, tick=k), _packet(2, 0.0, 2.0, tick=k), dt=dt))
    assert {n.id: n.c for n in seen} == pytest.approx({1: 3.0, 2: 0.0})
    assert relative_intensity([(5, 0.1)], dt) == 0.0 and relative_intensity([(5, 0.1), (5, 0.3)], dt) == 0.0


# ------------------------------------------------------------------ choosing a leader


def _seen(rid, c, *, phi=0.0, range_m=0.1, partner=-1):
    return Seen(rid, range_m, 0.5, phi, c, Payload(c=c, partner=partner))


def test_the_leader_is_the_most_excited_candidate_above_c_star_and_is_held_while_in_range():
    choice = LeaderChoice(0, load_preset("hand_tuned", BROADCAST).pairing)  # c* = 3, held 20 s
    assert choice.choose([_seen(1, 4.0), _seen(2, 5.0), _seen(3, 9.0, phi=None)], t=0.0, sensing=False) == 2
    assert choice.choose([_seen(1, 4.0), _seen(2, 0.0)], t=1.0, sensing=False) == 2  # calm now, but held
    assert choice.choose([_seen(1, 4.0), _seen(2, 0.0)], t=25.0, sensing=False) == 1  # the hold is over
    assert choice.choose([_seen(1, 2.0)], t=26.0, sensing=False) == 1  # held again, though now below c*
    assert choice.choose([_seen(2, 2.0)], t=27.0, sensing=False) is None  # 1 out of sight, 2 below c*


def test_the_leader_is_never_a_neighbour_that_follows_me_nor_one_without_my_bearing():
    choice = LeaderChoice(0, load_preset("hand_tuned", BROADCAST).pairing)
    assert choice.choose([_seen(1, 5.0, partner=0), _seen(2, 9.0, phi=None)], t=0.0, sensing=False) is None


def test_proximity_scoring_prefers_the_nearer_of_two_as_excited():
    choice = LeaderChoice(0, load_preset("hand_tuned").pairing)  # c_j / d_ij, c* = 0.8
    near, far = _seen(1, 2.0, range_m=0.05), _seen(2, 3.0, range_m=0.3)
    assert choice.choose([far, near], t=0.0, sensing=False) == 1


def test_a_stimulated_robot_that_leads_follows_no_one_while_it_senses_the_stimulus():
    choice = LeaderChoice(0, load_preset("announced").pairing)
    assert choice.choose([_seen(1, 5.0)], t=0.0, sensing=True) is None
    assert choice.choose([_seen(1, 5.0)], t=0.1, sensing=False) == 1  # the stimulus is gone: it pairs again


def test_a_hold_past_the_stimulus_keeps_a_leader_that_stopped_qualifying_for_hold_after_s_while_in_sight():
    def choice(hold_after: float) -> LeaderChoice:
        c = LeaderChoice(0, load_preset("robust", {"pairing.hold_after_s": hold_after}).pairing)  # c* 999, 9.8 s
        assert c.choose([_seen(1, ANNOUNCED_C), _seen(2, 0.3)], t=40.0, sensing=False) == 1  # 1 announces
        assert c.choose([_seen(1, ANNOUNCED_C), _seen(2, 0.3)], t=59.9, sensing=False) == 1  # past its 9.8 s hold
        return c

    calm = [_seen(1, 0.3), _seen(2, 0.3)]  # t_off: 1 stops announcing; no one is above c*
    assert choice(0.0).choose(calm, t=60.0, sensing=False) is None  # off: left at once
    held = choice(5.0)
    assert [held.choose(calm, t=t, sensing=False) for t in (60.0, 64.8)] == [1, 1]  # within 5 s of 59.9
    assert held.choose(calm, t=64.9, sensing=False) is None  # 5 s after it last announced
    lost = choice(5.0)
    assert lost.choose([_seen(1, 0.3, phi=None), _seen(2, 0.3)], t=60.0, sensing=False) is None  # no heading of it
    switched = choice(5.0)  # while 1 still announces, another announcer nearer wins as without the option
    near = [_seen(1, ANNOUNCED_C, range_m=0.5), _seen(3, ANNOUNCED_C, range_m=0.05)]
    assert switched.choose(near, t=60.0, sensing=False) == choice(0.0).choose(near, t=60.0, sensing=False)


def test_a_hold_yields_to_a_raised_announcement_unless_that_leaves_its_announcing_leader_alone():
    def leader_after(raised_c, others_follow_1, recruit=1.5):
        choice = LeaderChoice(0, load_preset("announced", {"pairing.announce_recruit": recruit}).pairing)
        assert choice.choose([_seen(1, ANNOUNCED_C), _seen(2, ANNOUNCED_C)], t=0.0, sensing=False) == 1  # tie: lower
        follower = _seen(4, 0.0, partner=1 if others_follow_1 else -1)
        return choice.choose([_seen(1, ANNOUNCED_C), _seen(2, raised_c), follower], t=0.064, sensing=False)

    assert leader_after(1.5 * ANNOUNCED_C, others_follow_1=True) == 2  # 1 keeps robot 4: I go to the lonely 2
    assert leader_after(1.5 * ANNOUNCED_C, others_follow_1=False) == 1  # I am 1's only follower: I stay
    assert leader_after(ANNOUNCED_C, others_follow_1=True) == 1  # not raised: the hold holds
    assert leader_after(1.5 * ANNOUNCED_C, others_follow_1=True, recruit=1.0) == 1  # option off: the hold holds


# ------------------------------------------------------------------ the announcement


def test_an_announced_c_is_believed_whatever_i_measure_and_only_with_the_option():
    seen = [_seen(1, 0.0)._replace(payload=Payload(c=ANNOUNCED_C)), _seen(2, 0.5)]
    assert [n.c for n in Announcement(load_preset("announced").pairing).heard(seen)] == [ANNOUNCED_C, 0.5]
    assert [n.c for n in Announcement(load_preset("hand_tuned").pairing).heard(seen)] == [0.0, 0.5]


def test_an_announcer_no_one_follows_calls_louder_until_one_does():
    ann = Announcement(load_preset("announced", {"pairing.announce_recruit": 2.0}).pairing)

    def sent(followed=False, sensing=True):
        return ann.broadcast_c(0.3, sensing=sensing, robot_id=3, seen=[_seen(1, 0.0, partner=3 if followed else -1)])

    assert [sent() for _ in range(3)] == [2 * ANNOUNCED_C, 4 * ANNOUNCED_C, 8 * ANNOUNCED_C]
    assert sent(followed=True) == ANNOUNCED_C  # 1 follows me: back to 1000
    assert max(sent() for _ in range(40)) == MAX_RECRUIT * ANNOUNCED_C
    assert sent(sensing=False) == 0.3 and sent() == 2 * ANNOUNCED_C  # the stimulus gone: my own c, then over again
    off = Announcement(load_preset("announced", {"pairing.announce_recruit": 1.0}).pairing)
    assert {off.broadcast_c(0.3, sensing=True, robot_id=3, seen=[]) for _ in range(5)} == {ANNOUNCED_C}


# ------------------------------------------------------------------ the whole step


def test_the_controller_turns_a_stimulated_robot_towards_the_stimulus():
    ctl = PairingController(0, load_preset("hand_tuned"))
    tx = ctl.step(_rx(0, stimulus=(0.0, 5.0)))
    assert tx.wheel_right_rpm > tx.wheel_left_rpm  # stimulus on the left: turn left
    assert ctl.last.w == pytest.approx(ctl.config.motion.w_max)


def test_the_controller_broadcasts_the_bearings_it_received_and_its_leader():
    ctl = PairingController(0, load_preset("paper"))
    tx = ctl.step(_rx(0, _packet(4, 0.0, 1.0), _packet(0, 0.0, 1.0)))  # its own echo is not a neighbour
    assert tx.payload.bearings == ((4, 0.5),) and tx.payload.partner == -1
    ctl = PairingController(0, load_preset("hand_tuned", BROADCAST))
    assert ctl.step(_rx(0, _packet(1, 4.0, 2.0), _packet(2, 5.0, 2.0))).payload.partner == 2


def test_a_follower_takes_its_leaders_control_vector_turned_into_its_own_frame():
    ctl = PairingController(0, load_preset("hand_tuned", BROADCAST))
    # the leader heads opposite to me (phi = beta_ij - beta_ji + pi = 0.5 - 0.5 + pi) and steers along its x
    ctl.step(_rx(0, _packet(1, 5.0, 0.5, a=(1.0, 0.0))))
    assert ctl.last.leader == 1 and ctl.last.d == pytest.approx((-1.0, 0.0), abs=1e-12)


@pytest.mark.parametrize("dt", [0.032, 0.064, 0.1])
def test_the_own_turn_rate_is_the_odometry_turn_over_the_rx_control_period(dt):
    ctl = PairingController(0, load_preset("hand_tuned"))
    ctl.step(_rx(0, dt=dt, odometry=(0.0, 0.5 * dt)))
    assert ctl.last.c_own == pytest.approx(0.5)


def test_a_robot_that_announces_the_stimulus_broadcasts_it_and_is_followed_though_it_does_not_turn():
    on = {"pairing.announce_stimulus": True}
    sensing = PairingController(3, load_preset("hand_tuned", on))
    assert sensing.step(_rx(0, robot_id=3, stimulus=(5.0, 5.0))).payload.c == ANNOUNCED_C
    assert sensing.step(_rx(1, robot_id=3)).payload.c == 0.0  # stimulus gone
    assert PairingController(3, load_preset("hand_tuned")).step(_rx(0, robot_id=3, stimulus=(5.0, 5.0))).payload.c < 1

    def partner(ctl, ticks=5):  # neighbours 1 and 2 hold their relative headings: measured c_j = 0 for both
        for k in range(ticks):
            out = ctl.step(_rx(k, _packet(1, 0.0, 2.0, tick=k), _packet(2, ANNOUNCED_C, 2.0, tick=k))).payload
        return out.partner

    assert partner(PairingController(0, load_preset("hand_tuned"))) == -1  # relative intensities: no one turns
    assert partner(PairingController(0, load_preset("hand_tuned", on))) == 2


def test_reset_forgets_neighbours_leader_and_filter_state():
    ctl = PairingController(0, load_preset("hand_tuned", BROADCAST))
    first = ctl.step(_rx(0, _packet(1, 5.0, 2.0)))
    ctl.step(_rx(1, _packet(2, 9.0, 2.0, tick=1)))
    ctl.reset()
    assert ctl.step(_rx(0, _packet(1, 5.0, 2.0))) == first


def test_the_flocking_controller_never_pairs_but_aligns_like_the_pairing_one():
    cfg = load_preset("hand_tuned", BROADCAST)
    flock, pair = FlockingController(0, cfg), PairingController(0, cfg)
    rx = _rx(0, _packet(1, 5.0, 2.0))
    assert flock.step(rx).payload.partner == -1 and flock.last.d == (0.0, 0.0)
    pair.step(rx)
    assert flock.last.h == pair.last.h and flock.last.p == pair.last.p and pair.last.leader == 1


# ------------------------------------------------------------------ the plug-in interface


def test_a_controller_is_named_by_module_and_class_or_a_short_name_and_bad_names_are_refused():
    assert controller_class("pairing") is PairingController
    assert controller_class("swarmsplit.agents.flocking:FlockingController") is FlockingController
    assert controller_factory("flocking", "paper")(4).robot_id == 4
    for spec, why in (
        ("nope", "expected module:Class"),
        ("no_such_module:X", "cannot import"),
        ("swarmsplit.agents.controller:Nope", "has no Nope"),
        ("swarmsplit.agents.config:Weights", "lacks"),
    ):
        with pytest.raises(ConfigError, match=why):
            controller_class(spec)


def test_the_check_is_the_protocol_member_by_member(monkeypatch):
    import dataclasses
    import types

    from swarmsplit.agents.interface import MEMBERS, SwarmController

    assert set(MEMBERS) == {"Config", "__init__", "reset", "step", "view"}
    assert all(hasattr(SwarmController, m) or m in SwarmController.__annotations__ for m in MEMBERS)

    @dataclasses.dataclass(frozen=True)
    class Cfg:
        name: str = "x"

    def make(**members):
        body = {
            "Config": Cfg,
            "__init__": lambda self, robot_id, config: None,
            "reset": lambda self: None,
            "step": lambda self, rx: None,
            "view": lambda self, tick: None,
        } | members
        module = types.ModuleType("fake_controllers")
        module.C = type("C", (), {k: v for k, v in body.items() if v is not None})
        monkeypatch.setitem(sys.modules, "fake_controllers", module)
        return "fake_controllers:C"

    controller_class(make())  # meets it
    for members, why in (
        ({"view": None}, "lacks view"),
        ({"Config": dict}, "Config is not a dataclass"),
        ({"step": 3}, "C.step is not a method"),
        ({"__init__": lambda self: None}, r"C\(robot_id, config\) is not how"),
    ):
        with pytest.raises(ConfigError, match=why):
            controller_class(make(**members))


def test_options_removed_from_presets_are_refused_with_where_to_read_about_them(tmp_path):
    with pytest.raises(ConfigError, match=r"pairing\.sticky_yields: removed"):
        load_preset("hand_tuned", {"pairing.sticky_yields": True})
    old = tmp_path / "old.toml"
    old.write_text('base = "hand_tuned"\n[perception]\ndt = 0.064\n')
    with pytest.raises(ConfigError, match=r"perception\.dt: the control period is the scenario's run\.dt"):
        load_preset(str(old))


def test_announce_recruit_without_the_announcement_is_refused_by_name():
    with pytest.raises(ConfigError, match=r"pairing\.announce_recruit"):
        load_preset("hand_tuned", {"pairing.announce_recruit": 1.2})
    with pytest.raises(ConfigError, match=r"pairing\.announce_recruit"):
        load_preset("announced", {"pairing.announce_recruit": 0.5})


def test_angles_stay_finite_for_a_neighbour_straight_behind():
    ctl = PairingController(0, load_preset("hand_tuned"))
    tx = ctl.step(_rx(0, Packet(1, 0.05, math.pi, 0, Payload(bearings=((0, 0.0),)))))
    assert all(math.isfinite(x) for x in (tx.wheel_left_rpm, tx.wheel_right_rpm, *tx.payload.a))


# ------------------------------------------------------------------ perception on the real board


def _tracked_table(**kw):
    return NeighbourTable(
        0,
        memory_ticks=kw.pop("memory", 5),
        intensity_source="relative",
        window_ticks=4,
        track_headings=True,
        k_w=5.0,
        w_max=6.28,
        **kw,
    )


def test_a_bearing_measured_ticks_ago_is_turned_by_my_rotation_since():
    table = _tracked_table()
    table.update(_rx(0))
    table.update(_rx(1, odometry=(0.0, 0.1)))  # I turn 0.1 rad a tick
    late = _packet(3, 0.0, 2.0, tick=0)._replace(bearing=0.8, age=2)  # measured at tick 0, read at tick 2
    (n,) = table.update(_rx(2, late, odometry=(0.0, 0.1)))
    assert n.bearing == pytest.approx(0.8 - 0.2)
    (n,) = table.update(_rx(3, odometry=(0.0, 0.1)))  # remembered: the bearing keeps turning with me
    assert n.bearing == pytest.approx(0.8 - 0.3)


def test_a_relative_heading_is_carried_between_packets_by_both_turns():
    table = _tracked_table()
    # j turns left at w = k_w * angle(a) = 5 * 0.1 = 0.5 rad/s; I turn right at 0.2 rad/s
    a_j = (math.cos(0.1), math.sin(0.1))
    (n,) = table.update(_rx(0, _packet(1, 0.0, 0.4, a=a_j, tick=0)))  # it reports its bearing of me: anchored
    phi0 = n.phi
    assert phi0 == pytest.approx(cm.relative_heading(0.5, 0.4))
    mute = Payload(a=a_j, bearings=((9, 1.0),))  # its next broadcasts name someone else
    for k in range(1, 5):
        (n,) = table.update(_rx(k, Packet(1, 0.1, 0.5, k, mute), odometry=(0.0, -0.2 * DT)))
    assert n.phi == pytest.approx(cm.wrap(phi0 + 4 * (0.5 + 0.2) * DT))
    assert n.c == pytest.approx(0.7)  # eq. 7 on the tracked phi: the rate at which it turns relative to me


def test_without_tracking_a_neighbour_that_does_not_name_me_has_no_relative_heading():
    table = NeighbourTable(0, memory_ticks=5, intensity_source="relative", window_ticks=4)
    table.update(_rx(0, _packet(1, 0.0, 0.4)))
    (n,) = table.update(_rx(1, Packet(1, 0.1, 0.5, 1, Payload(bearings=((9, 1.0),)))))
    assert n.phi is None and n.c == 0.0


def test_the_range_is_the_log_domain_median_of_the_window_and_an_outlier_does_not_move_it():
    table = NeighbourTable(0, memory_ticks=5, intensity_source="broadcast", window_ticks=3, range_window_ticks=5)
    for k, r in enumerate([0.20, 0.21, 0.19, 2.0, 0.20]):
        (n,) = table.update(_rx(k, _packet(1, 0.0, 0.3, tick=k, range_m=r)))
    assert n.range_m == pytest.approx(0.20)
    for k, r in enumerate([0.3, 0.3, 0.3, 0.3, 0.3], start=5):  # the window moves on: the old ones drop out
        (n,) = table.update(_rx(k, _packet(1, 0.0, 0.3, tick=k, range_m=r)))
    assert n.range_m == pytest.approx(0.3)


def test_a_range_quantile_above_the_median_lifts_a_spread_neighbour_and_leaves_an_agreeing_one():
    def estimate(ranges: list[float], q: float) -> float:
        table = NeighbourTable(
            0, memory_ticks=5, intensity_source="broadcast", window_ticks=3, range_window_ticks=5, range_quantile=q
        )
        for k, r in enumerate(ranges):
            (n,) = table.update(_rx(k, _packet(1, 0.0, 0.3, tick=k, range_m=r)))
        return n.range_m

    spread, agreeing = [0.02, 0.08, 0.04, 0.16, 0.10], [0.30] * 5
    assert estimate(spread, 0.5) == pytest.approx(0.08)  # the log-domain median: the middle one
    # the 0.75-quantile of the five log ranges: the fourth in order, exactly (position 0.75 * 4 = 3)
    assert estimate(spread, 0.75) == pytest.approx(0.10)
    assert estimate(spread, 0.6) == pytest.approx(math.exp(math.log(0.08) + 0.4 * (math.log(0.10) - math.log(0.08))))
    assert estimate(agreeing, 0.75) == pytest.approx(0.30) == estimate(agreeing, 0.5)


def test_eq_11_as_printed_pushes_along_the_relative_heading_not_the_bearing():
    rx = _rx(0, Packet(1, 0.05, 0.0, 0, Payload(bearings=((0, 0.0 - math.pi / 2 + math.pi),))))  # phi = pi/2
    by_bearing, by_heading = (
        PairingController(0, load_preset("paper", {"force.direction": "bearing"})),
        PairingController(0, load_preset("paper")),  # literal: along theta_j
    )
    by_bearing.step(rx)
    by_heading.step(rx)
    assert by_bearing.last.p[1] == pytest.approx(0.0) and by_bearing.last.p[0] != 0.0
    assert by_heading.last.p[0] == pytest.approx(0.0, abs=1e-12) and by_heading.last.p[1] != 0.0


def test_a_flock_memory_shorter_than_the_table_s_keeps_a_silent_neighbour_for_the_pairing_only():
    def run(flock_memory: int) -> PairingController:
        cfg = {"perception.neighbor_memory_ticks": 10, "perception.flock_memory_ticks": flock_memory}
        ctl = PairingController(0, load_preset("paper", {**cfg, "pairing.intensity_source": "broadcast"}))
        ctl.step(_rx(0, _packet(1, 5.0, 0.5), _packet(2, 0.0, 2.0)))
        for k in range(1, 6):  # 1, the fastest turner, falls silent; 2 is heard every tick
            ctl.step(_rx(k, _packet(2, 0.0, 2.0, tick=k)))
        return ctl

    short, every = run(2), run(1000)
    for ctl in (short, every):  # both still know 1, five ticks silent, and follow it (eq. 8)
        assert [(n.id, n.silent) for n in ctl.last.seen] == [(1, 5), (2, 0)]
        assert ctl.last.leader == 1
    phi_2 = next(n.phi for n in short.last.seen if n.id == 2)
    assert short.last.h == pytest.approx((math.cos(phi_2), math.sin(phi_2)))  # eq. 10 of 2 alone
    assert every.last.h != pytest.approx(short.last.h)  # eq. 10 of both


def test_a_follower_weighs_its_alignment_by_follower_alignment_and_a_robot_without_a_leader_does_not():
    def step(weight: float, *packets) -> PairingController:
        cfg = {**BROADCAST, "pairing.term": "follow", "weights.follower_alignment": weight}
        ctl = PairingController(0, load_preset("paper", cfg))
        ctl.step(_rx(0, *packets))
        return ctl

    leading = (_packet(1, 5.0, 0.5, a=(0.0, 1.0)), _packet(2, 0.0, 2.0))  # 1 turns fastest: the leader (eq. 8)
    full, weak = step(1.0, *leading), step(0.25, *leading)
    assert full.last.leader == weak.last.leader == 1 and full.last.h == weak.last.h
    w8 = load_preset("paper").weights

    def eq9(ctl: PairingController, alpha: float) -> tuple[float, float]:
        d = ctl.last
        return cm.control_vector(d.h, d.p, d.d, d.s, alpha=alpha, beta=w8.beta, gamma=w8.gamma, eta=w8.eta)

    assert weak.last.a == eq9(weak, 0.25 * w8.alpha) and full.last.a == eq9(full, w8.alpha)
    assert weak.last.a != full.last.a
    calm = (_packet(1, 0.0, 0.5), _packet(2, 0.0, 2.0))  # no one above c*: no leader, alpha whatever the weight
    assert step(0.25, *calm).last.leader is None and step(0.25, *calm).last.a == step(1.0, *calm).last.a


def test_a_nearer_alignment_sums_eq_10_over_the_neighbours_within_alignment_m_alone():
    def step(near: float) -> PairingController:
        ctl = PairingController(0, load_preset("paper", {"weights.alignment_m": near}))
        ctl.step(_rx(0, _packet(1, 0.0, 2.0, range_m=0.1), _packet(2, 0.0, -1.0, range_m=0.3)))
        return ctl

    every, near = step(100.0), step(0.2)
    assert [n.id for n in near.last.seen] == [n.id for n in every.last.seen] == [1, 2]  # both still neighbours
    phi = {n.id: n.phi for n in every.last.seen}
    assert near.last.h == pytest.approx((math.cos(phi[1]), math.sin(phi[1])))  # eq. 10 of 1 alone
    assert every.last.h == cm.alignment([phi[1], phi[2]]) != near.last.h  # eq. 10 of both
    assert near.last.p == every.last.p  # eq. 11-12 still read every neighbour


def test_eq_10_reads_the_neighbours_within_alignment_m_or_else_at_least_that_many_of_the_nearest():
    ranges = [0.3, 0.1, 0.6, 0.1]
    assert cm.aligned_with(ranges, 100.0, 0) == [0, 1, 2, 3] and cm.aligned_with(ranges, 100.0, 9) == [0, 1, 2, 3]
    assert cm.aligned_with(ranges, 0.35, 2) == cm.aligned_with(ranges, 0.35, 0) == [0, 1, 3]  # enough within
    assert cm.aligned_with(ranges, 0.2, 3) == [0, 1, 3]  # two within: the three nearest, in their own order
    assert cm.aligned_with(ranges, 0.05, 1) == [1] and cm.aligned_with([0.2, 0.2, 0.2], 0.1, 1) == [0]  # a tie
    assert cm.aligned_with(ranges, 0.05, 0) == [] and cm.aligned_with(ranges, 0.05, 9) == [0, 1, 2, 3]


def test_a_nearer_alignment_sums_eq_10_over_the_nearest_when_too_few_are_within_alignment_m():
    def step(at_least: int) -> PairingController:
        cfg = {"weights.alignment_m": 0.15, "weights.alignment_at_least": at_least}
        ctl = PairingController(0, load_preset("paper", cfg))
        ctl.step(
            _rx(
                0,
                _packet(1, 0.0, 2.0, range_m=0.3),
                _packet(2, 0.0, -1.0, range_m=0.1),
                _packet(3, 0.0, 0.5, range_m=0.2),
            )
        )
        return ctl

    one, two, every = step(1), step(2), step(3)
    phi = {n.id: n.phi for n in every.last.seen}
    assert one.last.h == pytest.approx((math.cos(phi[2]), math.sin(phi[2])))  # 2 alone is within 0.15 m
    assert two.last.h == cm.alignment([phi[2], phi[3]])  # too few within: the two nearest, in the table's order
    assert every.last.h == cm.alignment([phi[1], phi[2], phi[3]]) and one.last.p == every.last.p  # eq. 11-12: all
