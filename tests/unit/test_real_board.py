"""The real board's models, each against its parameters: the measured range table, occlusion, loss with
distance and with load, measurement on arrival, the payload budget, wheel slip, and their validation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarmsplit.bus_schema.messages import Payload, Tx
from swarmsplit.runtime.typed_toml import ConfigError
from swarmsplit.world.channel import Channel
from swarmsplit.world.draws import Draws
from swarmsplit.world.payload import A_BITS, BEARING_BITS, PayloadBudget, quantise_angle, quantise_c
from swarmsplit.world.real_board import CALIBRATION_A, CALIBRATION_B, load_range_table, occluded
from swarmsplit.world.scenario import load_scenario
from swarmsplit.world.sim import World

TABLE = load_range_table("", offset_m=0.07)


@pytest.mark.parametrize("gap_cm, row", [(0, 0), (10, 3), (30, 5), (60, 7)])
def test_measured_ranges_follow_the_tables_lognormal_power_at_its_rows(gap_cm, row):
    rng = Draws(1)
    d = np.full(200_000, 0.07 + gap_cm / 100)
    gap = TABLE.draw_gap_cm(d, rng)  # measured gaps, cm
    log_power = np.log((np.log(gap) - CALIBRATION_A) / CALIBRATION_B)  # the calibration curve, inverted
    assert log_power.mean() == pytest.approx(TABLE.mu[row], abs=0.002)
    assert log_power.std() == pytest.approx(TABLE.sigma[row], rel=0.01)


def test_the_30_cm_band_is_the_real_boards_14_to_55_cm():
    low, high = (100 * (TABLE.quantiles(0.37, z) - 0.07) for z in (1.0, -1.0))
    assert 13.0 < low < 15.0 and 54.0 < high < 57.0


def test_between_rows_the_law_is_interpolated_and_beyond_the_ends_the_end_segments_extended():
    rng = Draws(2)

    def median_log_power(distance):
        gap = TABLE.draw_gap_cm(np.full(100_000, distance), rng)
        return float(np.median(np.log((np.log(gap) - CALIBRATION_A) / CALIBRATION_B)))

    # 37.5 cm: half way between the 30 and 45 cm rows; 2 m: on the 60-80 cm segment's line, flat (equal rows)
    assert median_log_power(0.07 + 0.375) == pytest.approx(0.5 * (TABLE.mu[5] + TABLE.mu[6]), abs=0.003)
    assert median_log_power(2.0) == pytest.approx(TABLE.mu[-1], abs=0.003)
    # 1 cm closer than the table's zero gap: the 0-2 cm segment's line, one half-segment beyond its start
    slope = (TABLE.mu[1] - TABLE.mu[0]) / (TABLE.gap_cm[1] - TABLE.gap_cm[0])
    assert median_log_power(0.07 - 0.01) == pytest.approx(TABLE.mu[0] - slope, abs=0.003)


@pytest.mark.parametrize(
    "text, message",
    [
        (None, "no such file"),
        ("gap_cm\tmu\tsigma\n10\t7.0\t0.1\n5\t7.2\t0.1\n", "must increase"),
        ("0\t7.0\t0.1\n10\t7.0\t-0.1\n", "must not be negative"),
        ("0\t7.0\n", "expected gap_cm, mu and sigma"),
        ("0\t7.0\t0.1\n", "at least two rows"),
        ("0\t7.0\tnan\n5\t7\t0.1\n", "finite"),
    ],
)
def test_a_bad_range_table_is_refused_naming_the_field(tmp_path, text, message):
    path = tmp_path / "table.tsv"
    if text is not None:
        path.write_text(text)
    with pytest.raises(ConfigError, match=rf"rab\.range_table: .*{message}"):
        load_scenario(None, {"rab.range_model": "real_epuck", "rab.range_table": str(path)})


def test_a_robot_between_two_others_hides_them_from_each_other_and_one_aside_does_not():
    xy = np.array([[0.0, 0.0], [0.1, 0.0], [0.2, 0.0], [0.1, 0.1]])
    rx, tx = (np.array(v) for v in zip(*[(i, j) for i in range(4) for j in range(4) if i != j], strict=True))
    hidden = {(int(i), int(j)) for i, j, h in zip(rx, tx, occluded(xy, rx, tx, 0.0185), strict=True) if h}
    assert hidden == {(0, 2), (2, 0)}  # robot 1 stands between 0 and 2; robot 3, aside, hides no one
    # a robot behind the receiver is not between the two
    assert occluded(np.array([[0.0, 0.0], [0.1, 0.0], [-0.1, 0.0]]), np.array([0]), np.array([1]), 0.0185).tolist() == [
        False
    ]


def test_occlusion_removes_packets_in_a_packed_flock():
    kw = {"run.robots": 20, "init.square_m": 0.3, "run.duration_s": 0.064}
    open_, hidden = World(load_scenario(None, kw)), World(load_scenario(None, kw | {"rab.occlusion": True}))
    n_open = len(open_.sense_batch().packets)
    n_hidden = len(hidden.sense_batch().packets)
    assert 0 < n_hidden < n_open


def _channel(**fields):
    section = load_scenario(None, {f"channel.{k}": v for k, v in fields.items()}).channel
    return Channel(section, dt=0.064, range_m=0.4, rng=Draws(5))


def test_loss_grows_with_distance_as_p0_plus_growth_times_d_over_r_to_the_k():
    ch = _channel(loss=0.05, loss_at_range=0.45, loss_exponent=2.0)
    m = 400_000
    d = np.random.default_rng(3).uniform(0.0, 0.4, m)
    ch.send(0, np.zeros(m, dtype=np.int64), np.ones(m, dtype=np.int64), np.arange(m), d)
    kept = ch.deliver(0)[1]
    lost = np.ones(m, dtype=bool)
    lost[kept] = False
    for lo, hi in ((0.0, 0.05), (0.19, 0.21), (0.38, 0.4)):
        sel = (d >= lo) & (d < hi)
        mid = 0.5 * (lo + hi)
        assert lost[sel].mean() == pytest.approx(0.05 + 0.4 * (mid / 0.4) ** 2, abs=0.01)


def test_a_packet_arriving_with_m_others_survives_with_one_minus_q_to_the_m():
    ch = _channel(collision_per_packet=0.1)
    survived = []
    for tick in range(4000):
        ch.send(tick, np.arange(5), np.zeros(5, dtype=np.int64), np.arange(5))
        survived.append(len(ch.deliver(tick)[0]))
    assert np.mean(survived) / 5 == pytest.approx(0.9**4, abs=0.01)
    assert ch.counters.collided_load == 5 * 4000 - sum(survived)


def test_a_late_packet_is_measured_on_arrival_with_measure_at_delivery_only():
    kw = {
        "run.robots": 2,
        "init.square_m": 0.2,
        "channel.latency_ms": 128.0,
        "rab.bearing_noise_deg": 0.0,
        "rab.power_noise_sigma": 0.0,
    }
    ranges = {}
    for mode in ("send", "delivery"):
        world = World(load_scenario(None, kw | {"channel.measure_at": mode}))
        d0 = float(np.linalg.norm(world.pose[0, :2] - world.pose[1, :2]))
        for k in range(3):
            msgs = world.sense_batch().messages()
            move = Tx(0, k, 40.0, 40.0, Payload())  # robot 0 drives straight on
            world.step({0: move, 1: Tx(1, k, 0.0, 0.0, Payload())})
        d2 = float(np.linalg.norm(world.pose[0, :2] - world.pose[1, :2]))
        msgs = world.sense_batch().messages()  # tick 3: packets sent at tick 1 arrive
        (pk,) = [p for p in msgs[1].packets]
        ranges[mode] = (pk.range_m, pk.tick, pk.age)
        assert d0 != pytest.approx(d2, abs=1e-3)
    assert ranges["send"][1] == ranges["delivery"][1] == 1  # the payload of tick 1 either way
    assert ranges["send"][2] == 2 and ranges["delivery"][2] == 0  # measured two ticks ago, or on arrival


def test_the_payload_budget_quantises_every_field_and_rotates_the_bearings():
    budget = PayloadBudget(10, 4)
    assert budget.id_bits == 4 and budget.header_bits == 18 and budget.entries == 1
    bearings = tuple((k, 0.3 * k - 1.0) for k in range(4))
    p = Payload(c=2.345, w=0.7, a=(math.cos(0.5), math.sin(0.5)), bearings=bearings, partner=3)
    sent = [budget.pack(7, p) for _ in range(4)]
    assert [s.bearings[0][0] for s in sent] == [0, 1, 2, 3]  # one entry a tick, in turn
    q = sent[0]
    assert q.w == 0.0 and q.partner == 3 and q.c == pytest.approx(2.345, rel=0.05)
    assert math.atan2(q.a[1], q.a[0]) == pytest.approx(0.5, abs=math.pi / 2**A_BITS)
    assert q.bearings[0][1] == pytest.approx(-1.0, abs=math.pi / 2**BEARING_BITS)
    assert quantise_c(0.0) == 0.0 and quantise_c(1000.0) == pytest.approx(1000.0, rel=0.05)
    assert quantise_c(1e12) == pytest.approx(1e8, rel=0.05) and quantise_angle(math.pi, 6) == pytest.approx(math.pi)
    assert PayloadBudget(10, 0).pack(1, p) is p  # no budget: the payload as it was sent
    assert PayloadBudget(10, 8).entries == 3


def test_a_budget_too_small_for_the_header_is_refused_and_one_with_no_bearing_is_warned_about():
    with pytest.raises(ConfigError, match=r"channel\.payload_bytes: 2 bytes cannot hold"):
        load_scenario(None, {"channel.payload_bytes": 2})
    assert any("carries no bearing" in w for w in load_scenario(None, {"channel.payload_bytes": 3}).warnings())
    assert load_scenario(None, {"channel.loss": 1.0}).warnings() == [
        "every packet is lost on the channel (channel loss 1)"
    ]
    assert load_scenario("real_board").warnings() == []


def test_wheel_slip_makes_odometry_differ_from_the_true_motion_by_its_sigma():
    kw = {"run.robots": 50, "init.square_m": 3.0, "run.duration_s": 0.064 * 200}
    world = World(load_scenario(None, kw | {"odometry.slip_sigma": 0.05}))
    ratios = []
    for k in range(200):
        world.sense_batch()
        world.step({r: Tx(r, k, 30.0, 30.0, Payload()) for r in range(50)})
        ratios.append(world._odometry[:, 0] / (30.0 / world.platform.rpm_per_mps * world.dt))
    r = np.concatenate(ratios)
    assert r.mean() == pytest.approx(1.0, abs=0.005) and r.std() == pytest.approx(0.05 / math.sqrt(2), rel=0.05)
    exact = World(load_scenario(None, kw))
    exact.sense_batch()
    exact.step({r: Tx(r, 0, 30.0, 30.0, Payload()) for r in range(50)})
    assert np.all(exact._odometry[:, 0] == 30.0 / exact.platform.rpm_per_mps * exact.dt)


@pytest.mark.parametrize(
    "overrides, field",
    [
        ({"channel.loss_at_range": 1.5}, r"channel\.loss_at_range"),
        ({"channel.loss_exponent": 0.0}, r"channel\.loss_exponent"),
        ({"channel.collision_per_packet": -0.1}, r"channel\.collision_per_packet"),
        ({"channel.measure_at": "later"}, r"channel\.measure_at"),
        ({"channel.model": "gilbert_elliott", "channel.loss_at_range": 0.5}, r"channel\.loss_at_range"),
        ({"odometry.slip_sigma": 2.0}, r"odometry\.slip_sigma"),
        ({"rab.range_model": "exact"}, r"rab\.range_model"),
    ],
)
def test_every_new_field_is_validated_naming_it(overrides, field):
    with pytest.raises(ConfigError, match=field):
        load_scenario(None, overrides)
