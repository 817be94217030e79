"""The study's fast path (agents/batched.py) is the robots' own controller, bit for bit: stepped beside
one `agents.process.Agent` per robot on the same worlds, of every preset on every channel, of the flocking
baseline and of configurations drawn from the search space, every Tx it answers is the same to the last bit,
and so is every View the recording asks for and every tick of the world that follows."""

from __future__ import annotations

import math
import random
import tomllib
from pathlib import Path

import pytest

from swarmsplit.agents.batched import MAX_STATE_BYTES, RECORD, BatchedControllers, _hypot, config_record
from swarmsplit.agents.config import PRESETS, load_preset
from swarmsplit.agents.interface import BUILTIN, controller_factory
from swarmsplit.agents.process import Agent
from swarmsplit.bus_schema.rx_batch import ViewColumns
from swarmsplit.world.scenario import load_scenario
from swarmsplit.world.sim import World

ROOT = Path(__file__).resolve().parents[2]
LOSSY = {"channel.loss": 0.2, "channel.latency_ms": 64.0, "channel.jitter_ms": 40.0, "channel.reorder": False}
BURSTY = {"channel.model": "gilbert_elliott", "channel.ge_p_gb": 0.05, "channel.ge_p_bg": 0.3, "channel.rx_cap": 4}
CHANNELS = {"clean": (None, {}), "lossy": (None, LOSSY), "bursty": (None, BURSTY), "real_board": ("real_board", {})}
# the stimulus early, so that a short run sees the pairing, the holds and the announcements at work
SHORT = {"run.duration_s": 40.0, "stimulus.t_on": 10.0, "stimulus.t_off": 30.0}


def _same_run(controller: str, preset: str, overrides: dict, scenario: str | None, channel: dict) -> None:
    sc = load_scenario(scenario, {**SHORT, **channel})
    make = controller_factory(controller, preset, overrides)
    own, together = World(sc), World(sc)
    own.view_robots = together.view_robots = frozenset(range(0, sc.run.robots, 2))  # the recording's ask, of some
    agents = {i: Agent(i, make(i)) for i in range(sc.run.robots)}
    batched = BatchedControllers(sc.run.robots, make.config, pairing=BUILTIN.get(controller) == BUILTIN["pairing"])
    for k in range(sc.ticks):
        rx_own, rx_together = own.sense_batch(), together.sense_batch()
        ref = {i: agents[i].handle_rx(m) for i, m in rx_own.messages().items()}
        batch = batched.step(k, rx_together)
        got = batch.messages()
        assert got == ref, f"tick {k}: robots {[i for i in ref if ref[i] != got[i]]} answer otherwise"
        views = ViewColumns.of([v for i in sorted(ref) if (v := agents[i].take_view()) is not None])
        assert batched.views is not None and batched.views.same(views), f"tick {k}: the Views differ"
        own.step(ref)
        together.step(batch)  # the world takes the columns as they are (or packs them, with a payload budget)
    assert (own.history_pose == together.history_pose).all()


@pytest.mark.parametrize("channel", sorted(CHANNELS))
@pytest.mark.parametrize("preset", PRESETS)
def test_every_preset_on_every_channel_answers_the_same_bits(preset, channel):
    scenario, fields = CHANNELS[channel]
    _same_run("pairing", preset, {}, scenario, fields)


@pytest.mark.parametrize("channel", sorted(CHANNELS))
def test_the_flocking_baseline_answers_the_same_bits(channel):
    scenario, fields = CHANNELS[channel]
    _same_run("flocking", "calibrated", {}, scenario, fields)


@pytest.mark.parametrize("channel", ["lossy", "late"])
def test_tracking_without_the_neighbours_turn_answers_the_same_bits(channel):
    fields = LOSSY if channel == "lossy" else {"channel.latency_ms": 192.0}
    _same_run("pairing", "calibrated", {"perception.extrapolate_turn": False}, None, fields)


@pytest.mark.parametrize("quantile", [0.3, 0.75])
def test_a_range_quantile_off_the_median_answers_the_same_bits(quantile):
    _same_run("pairing", "robust", {"perception.range_quantile": quantile}, "real_board", {})


@pytest.mark.parametrize("scenario", [None, "real_board"])
def test_a_flock_memory_shorter_than_the_table_s_answers_the_same_bits(scenario):
    _same_run("pairing", "robust", {"perception.flock_memory_ticks": 4}, scenario, BURSTY if scenario is None else {})


@pytest.mark.parametrize("scenario", [None, "real_board"])
def test_a_follower_s_weaker_alignment_answers_the_same_bits(scenario):
    _same_run("pairing", "robust", {"weights.follower_alignment": 0.3}, scenario, BURSTY if scenario is None else {})


@pytest.mark.parametrize("scenario", [None, "real_board"])
def test_a_nearer_alignment_answers_the_same_bits(scenario):
    _same_run("pairing", "robust", {"weights.alignment_m": 0.3}, scenario, BURSTY if scenario is None else {})


@pytest.mark.parametrize("scenario", [None, "real_board"])
def test_a_nearer_alignment_with_at_least_some_neighbours_answers_the_same_bits(scenario):
    fields = {"weights.alignment_at_least": 2, "weights.alignment_m": 0.3}
    _same_run("pairing", "robust", fields, scenario, BURSTY if scenario is None else {})


@pytest.mark.parametrize("scenario", [None, "real_board"])
def test_a_hold_past_the_stimulus_answers_the_same_bits(scenario):
    _same_run("pairing", "robust", {"pairing.hold_after_s": 8.0}, scenario, BURSTY if scenario is None else {})


def test_the_kernel_reads_every_preset_field_by_its_name():
    cfg = load_preset("robust")
    rec = config_record(cfg)[0]
    fields = {
        f"{sec}_{f}"
        for sec in ("weights", "force", "pairing", "motion", "perception")
        for f in getattr(cfg, sec).__dataclass_fields__
    }
    assert set(RECORD.names) == fields
    assert rec["motion_k_w"] == cfg.motion.k_w and bool(rec["pairing_announce_stimulus"]) is True
    assert rec["perception_neighborhood_m"] == cfg.perception.neighborhood_m


@pytest.mark.parametrize("draw", range(6))
def test_configurations_drawn_from_the_search_space_answer_the_same_bits(draw):
    space = tomllib.loads((ROOT / "studies/search/departures/space.toml").read_text())["params"]
    rng = random.Random(draw)
    overrides = {}
    for key, p in space.items():
        if p["kind"] == "choice":
            value = rng.choice(p["choices"])
        elif p["kind"] == "bool":
            value = rng.random() < 0.5
        elif p["kind"] == "int":
            value = rng.randint(p["low"], p["high"])
        else:
            lo, hi = p["low"], p["high"]
            value = math.exp(rng.uniform(math.log(lo), math.log(hi))) if p.get("log") else rng.uniform(lo, hi)
        overrides[key.removeprefix("controller.")] = value
    load_preset("calibrated", overrides)  # a valid preset
    _same_run("pairing", "calibrated", overrides, None, LOSSY if draw % 2 else {})


def test_hypot_is_cpythons_to_the_last_bit():
    rng = random.Random(3)
    for _ in range(200_000):
        x = rng.gauss(0.0, 1.0) * 10.0 ** rng.randint(-6, 6)
        y = rng.gauss(0.0, 1.0) * 10.0 ** rng.randint(-6, 6)
        assert _hypot(x, y) == math.hypot(x, y), (x, y)
    for x, y in ((0.0, 0.0), (-0.0, 3.0), (5e-324, 1e-320), (math.inf, 1.0), (3.0, 4.0)):
        assert _hypot(x, y) == math.hypot(x, y)


def test_the_fast_path_is_refused_where_it_does_not_apply():
    cfg = load_preset("calibrated")
    assert BatchedControllers.supports(BUILTIN["pairing"], cfg, 10) is None
    assert "neither" in BatchedControllers.supports("tests.integration.plain_controller:StraightAhead", cfg, 10)
    assert "MB" in BatchedControllers.supports(BUILTIN["pairing"], cfg, 400_000)
    ten_thousand = BatchedControllers.state_bytes(10_000, cfg)
    assert ten_thousand == 10 * BatchedControllers.state_bytes(1_000, cfg)  # a table of slots a robot, not n x n
    assert ten_thousand < MAX_STATE_BYTES  # so 10 000 robots keep the fast path (as n x n: 8 GB)
