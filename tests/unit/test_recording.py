"""The recording: a handful of entities at any swarm size, a size linear in robots x ticks, the robots' view,
and several runs side by side."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

from swarmsplit.tools.experiment.launch import RunRequest, run
from swarmsplit.tools.review.viewer import rerun_command
from swarmsplit.world.scenario import load_scenario


def _record(tmp: Path, name: str, robot_view: str = "off", **scenario) -> Path:
    out = tmp / name
    scenario = load_scenario(None, {"stimulus.t_on": 2.0, "stimulus.t_off": 4.0, **scenario})
    req = RunRequest(
        scenario=scenario, preset="announced", out=out, transport="inproc", progress=False, robot_view=robot_view
    )
    assert run(req).exit_code == 0
    return out


def _entities(rrd: Path) -> set[str]:
    """The entity paths of a recording's data store (from `rerun rrd print -v`; blueprint chunks left out)."""
    text = subprocess.run(
        [*rerun_command(), "rrd", "print", "-v", str(rrd)], capture_output=True, text=True, timeout=120
    ).stdout
    names, store, lines = set(), "", text.splitlines()
    for i, line in enumerate(lines):
        if "store_id: StoreId(" in line and i + 1 < len(lines):
            store = lines[i + 1].strip().rstrip(",")
        elif line.startswith("Chunk(") and store == "Recording":
            names.add(line.split(" - ")[1])
    return names


def test_the_swarm_is_a_few_entities_whatever_its_size_and_the_size_grows_with_robots_times_ticks(tmp_path):
    small = _record(tmp_path, "small", **{"run.robots": 5, "run.duration_s": 6.0})
    large = _record(tmp_path, "large", **{"run.robots": 40, "run.duration_s": 6.0})
    _record(tmp_path, "longer", **{"run.robots": 5, "run.duration_s": 24.0})
    assert _entities(small / "run.rrd") == _entities(large / "run.rrd")  # one entity per kind, not per robot
    size = {name: (tmp_path / name / "run.rrd").stat().st_size for name in ("small", "large", "longer")}
    # 4 x the ticks costs at most about 4 x the bytes (trails are appended, never logged again)
    assert size["longer"] < 5 * size["small"]
    assert size["large"] < 10 * size["small"]  # 8 x the robots


def test_the_robots_view_records_each_robots_neighbours_leader_terms_c_and_leader_over_time(tmp_path):
    out = _record(tmp_path, "view", robot_view="auto", **{"run.robots": 4, "run.duration_s": 4.0})
    names = _entities(out / "run.rrd")
    for rid in range(4):
        assert {
            f"/view/world/{rid}/heard",
            f"/view/world/{rid}/leader",
            f"/view/world/{rid}/terms",
            f"/view/c/{rid}",
            f"/view/leader/{rid}",
        } <= names
    off = _record(tmp_path, "off", robot_view="off", **{"run.robots": 4, "run.duration_s": 4.0})
    assert not any(n.startswith("/view") for n in _entities(off / "run.rrd"))


def test_a_large_swarm_is_recorded_at_a_level_of_detail_a_viewer_can_draw(tmp_path):
    from swarmsplit.world.recording import ROBOTS_PER_FRAME, SERIES_ROBOTS_MAX, level_of_detail

    assert level_of_detail(10)[0] == 1 and level_of_detail(ROBOTS_PER_FRAME)[0] == 1
    every, lines = level_of_detail(1000)
    assert every == 10 and len(lines) == SERIES_ROBOTS_MAX and lines[0] == 0 and lines[-1] == 999
    assert list(level_of_detail(7)[1]) == list(range(7))
    # 400 robots a frame every 4 ticks: about the bytes of 100 robots every tick, not 4 times them
    small = _record(tmp_path, "n100", **{"run.robots": 100, "run.duration_s": 3.0})
    large = _record(tmp_path, "n400", **{"run.robots": 400, "run.duration_s": 3.0})
    ratio = (large / "run.rrd").stat().st_size / (small / "run.rrd").stat().st_size
    assert ratio < 2.0, ratio


def test_several_runs_replay_side_by_side_in_one_recording(tmp_path):
    from swarmsplit.tools.review.compare import compare_recording

    a = _record(tmp_path, "clean", **{"run.robots": 4, "run.duration_s": 3.0})
    b = _record(tmp_path, "lossy", **{"run.robots": 4, "run.duration_s": 3.0, "channel.loss": 0.5})
    rrd = compare_recording([a, b], tmp_path / "compare.rrd")
    names = _entities(rrd)
    assert {"/runs/clean/world/robots", "/runs/lossy/world/robots", "/runs/clean/series/heading"} <= names
    r = subprocess.run([*rerun_command(), "rrd", "verify", str(rrd)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert json.loads((a / "summary.json").read_text())["robots"] == 4


def test_a_missing_run_is_a_clear_error():
    from swarmsplit.runtime.typed_toml import ConfigError
    from swarmsplit.tools.review.compare import ReplayedWorld

    with pytest.raises(ConfigError, match="not a run directory"):
        ReplayedWorld(Path("/nonexistent"))


def test_the_recording_reads_as_the_figures_degrees_a_stimulus_band_subgroup_colours_and_an_arena_with_axes():
    import numpy as np
    import rerun as rr

    from swarmsplit.world.recording import PALETTE, STIMULUS_BANDS, Recorder
    from swarmsplit.world.sim import World

    sent: dict[str, list] = {}
    logged: dict[str, object] = {}

    class Stream:  # what the recorder sends, kept
        def send_columns(self, path, indexes, columns):
            sent.setdefault(path, []).append(columns)

        def log(self, path, value, static=False):
            logged[path] = value

        def set_time(self, *a, **kw):
            pass

        def flush(self):
            pass

        def disconnect(self):
            pass

    sc = load_scenario(None, {"run.duration_s": 3.0, "stimulus.t_on": 1.0, "stimulus.t_off": 2.0})
    world = World(sc)
    rec = Recorder(None, run_id="t", world=world, stream=Stream())
    world.pose[:, 2] = np.linspace(-3.0, 3.0, world.n)  # headings across the circle
    for _ in range(sc.ticks):
        world.sense_batch()
        world.step({})
        rec.log(world)
    rec.close(world)

    def values(path):
        return np.concatenate(
            [
                np.asarray(c.as_arrow_array().flatten(), dtype=float)
                for cols in sent[path]
                for c in cols
                if "scalars" in str(c.component_descriptor())
            ]
        )

    heading = values("series/heading")
    assert np.nanmax(np.abs(heading)) > 150.0 and np.nanmax(np.abs(heading)) <= 180.0  # degrees, not radians
    band = values("series/heading/stimulus")
    assert np.nanmax(band) == STIMULUS_BANDS["heading"] and np.isnan(band).any()  # on during the stimulus only
    assert {"world/axes/frame", "world/axes/scale", "world/axes/labels"} <= set(logged)
    lines = logged["series/heading"]
    assert isinstance(lines, rr.SeriesLines)
    colours = np.asarray(lines.colors.as_arrow_array().to_pylist())  # by the final subgroup: a group's one colour
    assert (
        len(set(colours.tolist())) <= len(set(world.labels().tolist()))
        and colours[0] == rr.components.Color(PALETTE[0]).rgba
    )
