"""The sweep tool: grids, resuming, aggregates with Wilson intervals."""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
from pathlib import Path

import pytest

from swarmsplit.runtime.typed_toml import ConfigError
from swarmsplit.tools.options import parse_grid, split_values
from swarmsplit.tools.studies.sweep import SweepRequest, cells_of, sweep, wilson
from tests.conftest import pid_alive, wait_until
from tests.integration.test_multiprocess import children_of

pytestmark = pytest.mark.timeout(300)


def test_values_split_on_commas_outside_brackets():
    assert split_values("0,0.1, 0.3") == ["0", "0.1", "0.3"]
    assert split_values("[[5,5],[5,-5]],[[1,2],[3,4]]") == ["[[5,5],[5,-5]]", "[[1,2],[3,4]]"]
    assert parse_grid(["channel.loss=0,0.5", "controller.pairing.term=follow"]) == {
        "channel.loss": [0, 0.5],
        "controller.pairing.term": ["follow"],
    }
    with pytest.raises(ConfigError, match="key=v1"):
        parse_grid(["channel.loss"])
    for left_out in ("channel.loss=0,,0.1", "channel.loss=0,0.1,"):  # a value left out is not dropped
        with pytest.raises(ConfigError, match="an empty value"):
            parse_grid([left_out])


def test_wilson_interval_matches_known_values():
    lo, hi = wilson(45, 50)
    assert lo == pytest.approx(0.7864, abs=1e-3) and hi == pytest.approx(0.9565, abs=1e-3)
    assert wilson(0, 20)[0] == 0.0 and wilson(20, 20)[1] == 1.0
    # every run split (or none): the bound is exactly 1 (0), not an ulp inside it, so the plot's error bar
    # (rate - bound) is never negative (10 / 10 once gave 0.9999999999999999 and a failed figure)
    assert all(wilson(n, n)[1] == 1.0 and wilson(0, n)[0] == 0.0 for n in range(1, 301))


def test_a_sweep_runs_every_cell_once_resumes_and_aggregates(tmp_path):
    req = SweepRequest(
        out=tmp_path / "sw",
        grid={"channel.loss": [0.0, 0.5], "stimulus.vectors": [[[5, 5], [5, -5]]]},
        seeds=2,
        jobs=2,
        fixed={"run.duration_s": 3.0, "run.robots": 4},
        progress=False,
    )
    rows, agg, failed = sweep(req)
    assert failed == 0 and len(rows) == 4 and len(agg) == 2
    assert {(r["channel.loss"], r["seed"]) for r in rows} == {(0.0, 0), (0.0, 1), (0.5, 0), (0.5, 1)}
    with (req.out / "results.csv").open() as f:
        table = list(csv.DictReader(f))
    assert len(table) == 4 and "check_omega_settled" in table[0] and "comms_dropped" in table[0]
    from swarmsplit.tools.experiment.provenance import commit

    made_at = commit()  # the code the runs were made at, said in each row and in the aggregate
    if made_at["commit"]:
        want = made_at["commit"][:7] + ("+dirty" if made_at["dirty"] else "")
        assert {r["commit"] for r in table} == {want} and all(a["commits"] == want for a in agg)
    assert all(a["runs"] == 2 and 0.0 <= a["ci95_low"] <= a["split_rate"] <= a["ci95_high"] <= 1.0 for a in agg)
    assert (req.out / "aggregate.md").read_text().count("\n") == 4
    assert (req.out / "split_rate.png").stat().st_size > 0

    # resuming: a finished cell is not rerun; a new seed is
    stamp = {c.name: (req.out / "cells" / c.name / "summary.json").stat().st_mtime_ns for c in cells_of(req)}
    req.seeds = 3
    rows, agg, failed = sweep(req)
    assert len(rows) == 6
    for name, mtime in stamp.items():
        assert (req.out / "cells" / name / "summary.json").stat().st_mtime_ns == mtime
    s = json.loads((req.out / "cells" / cells_of(req)[0].name / "summary.json").read_text())
    assert s["sweep_cell"]["combo"]["channel.loss"] == 0.0


def test_a_run_made_from_a_preset_edited_since_runs_again_instead_of_joining_the_results(tmp_path, capsys):
    preset = tmp_path / "mine.toml"
    preset.write_text('base = "calibrated"\n[pairing]\nc_star = 0.25\n')
    req = SweepRequest(
        out=tmp_path / "sw",
        grid={},
        seeds=2,
        jobs=1,
        preset=str(preset),
        fixed={"run.duration_s": 2.0, "run.robots": 3},
        progress=False,
    )
    sweep(req)
    capsys.readouterr()
    preset.write_text('base = "calibrated"\n[pairing]\nc_star = 0.125\n')
    rows, _, failed = sweep(req)
    assert failed == 0 and len(rows) == 2
    assert "2 finished runs were made from another preset or scenario" in capsys.readouterr().err
    for c in cells_of(req):
        s = json.loads((req.out / "cells" / c.name / "summary.json").read_text())
        assert s["controller_config"]["pairing"]["c_star"] == 0.125
    sweep(req)  # made as it is now: kept
    assert "finished runs were made" not in capsys.readouterr().err


def test_a_run_recorded_before_a_field_existed_is_kept_unless_the_preset_sets_it_otherwise(tmp_path, capsys):
    from swarmsplit.agents.config import ADDED_FIELDS

    preset = tmp_path / "mine.toml"
    preset.write_text('base = "announced"\n')  # a preset that sets no added field otherwise
    req = SweepRequest(
        out=tmp_path / "sw", grid={}, seeds=1, jobs=1, preset=str(preset), fixed={"run.duration_s": 2.0}, progress=False
    )
    sweep(req)
    (cell,) = cells_of(req)
    summary = req.out / "cells" / cell.name / "summary.json"
    s = json.loads(summary.read_text())
    for dotted in ADDED_FIELDS:  # the summary as a run made before the fields existed wrote it
        section, name = dotted.split(".", 1)
        del s["controller_config"][section][name]
    summary.write_text(json.dumps(s))
    capsys.readouterr()
    sweep(req)
    assert "finished runs were made" not in capsys.readouterr().err  # the same run: kept
    preset.write_text('base = "announced"\n[perception]\nrange_quantile = 0.7\n')
    sweep(req)
    assert "1 finished runs were made from another preset or scenario" in capsys.readouterr().err


def test_the_configuration_check_sees_a_packaged_base_preset_edited_within_one_process():
    import os
    from importlib import resources

    from swarmsplit.tools.studies.sweep import _packaged

    base = Path(str(resources.files("swarmsplit.agents").joinpath("presets/calibrated.toml")))
    before, st = _packaged(), base.stat()
    try:  # a newer version of the file, its contents untouched (other tests may be reading it)
        os.utime(base, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000))
        assert _packaged() != before
    finally:
        os.utime(base, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert _packaged() == before


def test_a_bad_value_fails_before_any_run(tmp_path):
    req = SweepRequest(out=tmp_path / "bad", grid={"channel.loss": [0.1, 7.0]}, seeds=1, progress=False)
    with pytest.raises(ConfigError, match=r"channel\.loss"):
        sweep(req)
    assert not (tmp_path / "bad" / "cells").exists()


def test_a_sweep_without_a_grid_is_one_combination_of_the_fixed_values(tmp_path):
    req = SweepRequest(
        out=tmp_path / "one", grid={}, seeds=2, jobs=1, fixed={"run.duration_s": 2.0, "run.robots": 3}, progress=False
    )
    rows, agg, failed = sweep(req)
    assert failed == 0 and len(rows) == 2 and len(agg) == 1 and agg[0]["runs"] == 2
    s = json.loads((req.out / "cells" / cells_of(req)[0].name / "summary.json").read_text())
    assert s["robots"] == 3


def test_terminating_a_sweep_stops_its_workers_and_the_same_sweep_resumes_rerunning_only_the_unfinished(cli, tmp_path):
    out = tmp_path / "sw"
    # two short runs finish at once; the two long ones (100 robots for 600 s: many seconds even in process, however
    # fast the machine) are under way when the sweep is stopped
    args = (
        "sweep",
        "--out",
        str(out),
        "--set",
        "run.duration_s=2,600",
        "--fix",
        "run.robots=100",
        "--seeds",
        "2",
        "--jobs",
        "2",
        "--quiet",
    )
    p = cli.start(*args)
    req = SweepRequest(out=out, grid={"run.duration_s": [2, 600]}, seeds=2, jobs=2, fixed={"run.robots": 100})
    cells = cells_of(req)
    short, long = cells[:2], cells[2:]

    def done(cell) -> bool:
        try:
            return json.loads((out / "cells" / cell.name / "summary.json").read_text())["completed"]
        except (OSError, ValueError, KeyError):
            return False

    assert wait_until(
        lambda: all(done(c) for c in short) and all((out / "cells" / c.name).is_dir() for c in long), timeout=60
    )
    workers = children_of(p.pid)
    cli.extra_pids.extend(workers)
    assert not any(done(c) for c in long)
    stamps = {c.name: (out / "cells" / c.name / "summary.json").stat().st_mtime_ns for c in short}
    os.kill(p.pid, signal.SIGTERM)
    assert p.wait(timeout=30) == 130
    assert wait_until(lambda: not any(pid_alive(k) for k in workers), timeout=10)
    assert not any(done(c) for c in long)  # left incomplete

    r = cli.run(*args, timeout=240)  # the same command again
    assert r.returncode == 0, r.stderr[-2000:]
    assert all(done(c) for c in cells)
    assert {c.name: (out / "cells" / c.name / "summary.json").stat().st_mtime_ns for c in short} == stamps
    with (out / "results.csv").open() as f:
        got = sorted(float(row["duration_s"]) for row in csv.DictReader(f))
    assert got == pytest.approx([round(2 / 0.064) * 0.064] * 2 + [round(600 / 0.064) * 0.064] * 2)


def test_the_heading_plot_shows_every_run_that_reached_t_on(tmp_path):
    from swarmsplit.tools.studies.sweep import plot_by_heading

    rows = [
        {"k": 1, "seed": 0, "split": True, "flock_heading_at_t_on_deg": 10.0},
        {"k": 1, "seed": 1, "split": False, "flock_heading_at_t_on_deg": -170.0},
        {"k": 2, "seed": 0, "split": True, "flock_heading_at_t_on_deg": 95.0},
    ]
    path = plot_by_heading(rows, ["k"], tmp_path)
    assert path == tmp_path / "split_by_heading.png" and path.stat().st_size > 0
    assert plot_by_heading([{"k": 1, "split": False, "flock_heading_at_t_on_deg": None}], ["k"], tmp_path / "x") is None


def test_a_sweep_on_a_dask_cluster_gives_the_local_pools_results_row_for_row(tmp_path):
    from dask.distributed import LocalCluster

    preset = tmp_path / "mine.toml"  # a preset file: it must travel to the workers with each cell
    preset.write_text('base = "announced"\n[motion]\nv_max = 0.025\n')
    common = dict(
        grid={"channel.loss": [0.0, 0.3]},
        seeds=2,
        fixed={"run.duration_s": 4.0, "run.robots": 5},
        preset=str(preset),
        progress=False,
    )
    local = SweepRequest(out=tmp_path / "local", jobs=2, **common)
    rows_local, _, failed_local = sweep(local)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        remote = SweepRequest(out=tmp_path / "dask", dask=cluster.scheduler_address, **common)
        rows_dask, _, failed_dask = sweep(remote)
    assert failed_local == failed_dask == 0 and len(rows_dask) == 4
    timing = {"wall_s", "ticks_per_s"}
    assert [{k: v for k, v in r.items() if k not in timing} for r in rows_dask] == [
        {k: v for k, v in r.items() if k not in timing} for r in rows_local
    ]
    s = json.loads((remote.out / "cells" / cells_of(remote)[0].name / "summary.json").read_text())
    assert s["preset"] == str(preset) and s["controller_config"]["motion"]["v_max"] == 0.025


def test_a_dask_address_with_no_scheduler_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setattr(
        "swarmsplit.tools.studies.sweep.DASK_CONNECT_TIMEOUT_S", 1.0
    )  # nothing listens: no need for 10 s
    req = SweepRequest(
        out=tmp_path / "x", grid={}, seeds=1, fixed={"run.duration_s": 1.0}, progress=False, dask="tcp://127.0.0.1:1"
    )
    with pytest.raises(ConfigError, match=r"--dask tcp://127\.0\.0\.1:1: no Dask scheduler there"):
        sweep(req)


def test_a_grid_may_vary_the_preset_and_the_scenario_and_swarmsplit_table_joins_sweeps(cli, tmp_path):
    mine = tmp_path / "mine.toml"
    mine.write_text('base = "announced"\n[motion]\nv_max = 0.025\n')
    fixed = {"run.duration_s": 3.0, "run.robots": 4}
    a = SweepRequest(
        out=tmp_path / "presets",
        grid={"preset": ["calibrated", str(mine)]},
        seeds=2,
        jobs=2,
        fixed=fixed,
        progress=False,
    )
    b = SweepRequest(
        out=tmp_path / "scenarios",
        grid={"scenario": ["paper", "real_board"]},
        seeds=2,
        jobs=2,
        fixed=fixed,
        progress=False,
    )
    for req in (a, b):
        _, agg, failed = sweep(req)
        assert failed == 0 and len(agg) == 2
    s = {json.loads(p.read_text())["preset"] for p in (a.out / "cells").glob("*/summary.json")}
    assert s == {"calibrated", str(mine)}
    assert (a.out / "split_rate.png").stat().st_size > 0  # the presets on the x axis
    boards = {json.loads(p.read_text())["scenario"] for p in (b.out / "cells").glob("*/summary.json")}
    assert boards == {"paper", "real_board"}
    r = cli.run("table", str(a.out), str(b.out))
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    assert lines[0].startswith("| sweep | preset | scenario | runs |") and len(lines) == 2 + 4
    assert "| real_board |" in r.stdout and "failures" in lines[0]
    for req in (a, b):  # as committed: the tables without the runs (cells/ is not kept), the same table
        shutil.rmtree(req.out / "cells")
    again = cli.run("table", str(a.out), str(b.out))
    assert again.returncode == 0 and again.stdout == r.stdout, again.stderr
    bad = cli.run("table", str(tmp_path / "nothing"))
    assert bad.returncode == 2 and "not a sweep directory" in bad.stderr


def test_an_ablation_tries_each_differing_field_alone_both_ways_in_one_sweep(cli, tmp_path):
    a, b = tmp_path / "a.toml", tmp_path / "b.toml"
    a.write_text('base = "hand_tuned"\nname = "a"\n[motion]\nk_w = 3.0\n[weights]\nalpha = 6.0\n')
    b.write_text('base = "hand_tuned"\nname = "b"\n')
    out = tmp_path / "ablate"
    r = cli.run(
        "ablate",
        "--out",
        str(out),
        "--preset",
        str(a),
        "--against",
        str(b),
        "--seeds",
        "2",
        "--jobs",
        "2",
        "--fix",
        "run.duration_s=6",
        "--fix",
        "stimulus.t_on=2",
        "--fix",
        "stimulus.t_off=4",
        "--quiet",
        timeout=300,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    table = list(csv.DictReader((out / "ablation.csv").open()))
    assert [row["variant"] for row in table] == [
        str(a),
        str(b),
        f"{a} with weights.alpha as in {b}",
        f"{b} with weights.alpha as in {a}",
        f"{a} with motion.k_w as in {b}",
        f"{b} with motion.k_w as in {a}",
    ]
    assert all(row["runs"] == "2" for row in table)
    cells = {
        json.loads(p.read_text())["controller_config"]["weights"]["alpha"]
        for p in (out / "cells").glob("*/summary.json")
    }
    assert cells == {6.0, 2.0} and len(list((out / "cells").glob("*/summary.json"))) == 12
    assert "| variant | value | split rate | 95 % CI | change | failures |" in (out / "ablation.md").read_text()


def test_an_ablation_under_conditions_pools_them_and_counts_each(cli, tmp_path):
    a, b = tmp_path / "a.toml", tmp_path / "b.toml"
    a.write_text('base = "hand_tuned"\nname = "a"\n[motion]\nk_w = 3.0\n')
    b.write_text('base = "hand_tuned"\nname = "b"\n')
    out = tmp_path / "ablate"
    short = ["--fix", "run.duration_s=6", "--fix", "stimulus.t_on=2", "--fix", "stimulus.t_off=4"]
    conditions = ["--condition", "clean:channel.loss=0", "--condition", "board:scenario=real_board,channel.loss=0.1"]
    r = cli.run(
        "ablate",
        "--out",
        str(out),
        "--preset",
        str(a),
        "--against",
        str(b),
        "--seeds",
        "1",
        "--jobs",
        "2",
        *short,
        *conditions,
        "--quiet",
        timeout=300,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    table = list(csv.DictReader((out / "ablation.csv").open()))
    assert len(table) == 4 and all(row["runs"] == "2" for row in table)  # 1 seed x 2 conditions a variant
    assert all(int(row["splits:clean"]) + int(row["splits:board"]) == int(row["splits"]) for row in table)
    scenarios = {json.loads(p.read_text())["scenario"] for p in (out / "cells").glob("*/summary.json")}
    assert scenarios == {"paper", "real_board"}
    assert "under 2 conditions pooled (clean, board)" in (out / "ablation.md").read_text()
    bad = cli.run("ablate", "--out", str(out), "--preset", str(a), "--against", str(b), "--condition", "nocolon")
    assert bad.returncode == 2 and "--condition 'nocolon'" in bad.stderr
