"""A seconds-long smoke of `swarmsplit bench` (benchmarks are never timed tests)."""

from __future__ import annotations

import json

import pytest

pytestmark = pytest.mark.timeout(240)


def test_bench_smoke_measures_system_floor_and_world_scaling(cli, tmp_path):
    out = tmp_path / "bench.json"
    r = cli.run(
        "bench",
        "--robots",
        "3",
        "--ticks",
        "15",
        "--warmup",
        "3",
        "--repeats",
        "1",
        "--world-scaling",
        "10,50",
        "--out",
        str(out),
        "--quiet",
    )
    assert r.returncode == 0, r.stderr[-3000:]
    res = json.loads(out.read_text())
    (s,) = res["system"]
    (f,) = res["floor"]
    assert s["robots"] == f["robots"] == 3 and s["ticks"] == 15
    assert s["missed"] == 0 and f["missed"] == 0
    assert s["ticks_per_s"] > 0 and s["ratio_to_floor"] > 0 and s["floor_tick_ms"] == f["tick_ms"]
    assert s["agent_peak_rss_mb_max"] > 0 and s["world_peak_rss_mb"] > 0
    # each robot's own path, from the line it writes as it exits; the floor's echo robots have none
    assert s["agent_own_path_us_per_tick"] > 0 and f["agent_own_path_us_per_tick"] is None
    assert s["rx_bytes"] > 0 and s["tx_bytes"] > 0
    assert s["world_alone_ms"] > 0 and s["floor_plus_world_ms"] == s["floor_tick_ms"] + s["world_alone_ms"]
    assert s["floor_plus_world_realtime_factor"] == pytest.approx(1000 * 0.064 / s["floor_plus_world_ms"])
    assert s["floor_plus_world_realtime_factor"] < f["realtime_factor"]  # the floor alone is faster
    assert [w["robots"] for w in res["world_scaling"]] == [10, 50]
    assert all(w["packets_per_tick"] > 0 for w in res["world_scaling"])
    assert "ratio to floor" in r.stdout and "floor + world alone" in r.stdout


def test_medians_of_an_even_number_of_runs_keep_counts_as_integers():
    from swarmsplit.tools.bench.system import _median_row

    rows = [{"robots": 10, "missed": 0, "tick_ms": 4.0}, {"robots": 10, "missed": 2, "tick_ms": 5.0}]
    out = _median_row(rows)
    assert out == {"robots": 10, "missed": 0, "tick_ms": 4.5} and type(out["robots"]) is int


def test_bench_recording_smoke_measures_runs_with_and_without_the_recording(cli, tmp_path):
    out = tmp_path / "rec.json"
    r = cli.run(
        "bench",
        "--recording",
        "--recording-robots",
        "4",
        "--recording-seconds",
        "2",
        "--repeats",
        "1",
        "--out",
        str(out),
        "--quiet",
    )
    assert r.returncode == 0, r.stderr[-3000:]
    (row,) = json.loads(out.read_text())["rows"]
    assert row["robots"] == 4 and row["ticks"] > 0 and row["rrd_mb"] > 0
    assert row["ticks_per_s_recorded"] > 0 and row["ticks_per_s_not_recorded"] > 0
    assert row["cost"] == pytest.approx(1 - row["ticks_per_s_recorded"] / row["ticks_per_s_not_recorded"])
    assert "not run" in r.stdout  # no viewer asked for
    bad = cli.run("bench", "--recording", "--recording-seconds", "0")
    assert bad.returncode == 2 and "--recording-seconds" in bad.stderr


def test_bench_soak_smoke_samples_the_world_and_every_robot_process(cli, tmp_path):
    out = tmp_path / "soak.json"
    r = cli.run(
        "bench", "--soak", "--soak-robots", "3", "--soak-minutes", "0.25", "--out", str(out), "--quiet", timeout=120
    )
    assert r.returncode == 0, r.stderr[-3000:]
    res = json.loads(out.read_text())
    assert res["completed"] and res["ticks"] == round(15 / 0.064) and res["agents_sampled"] == 3
    assert res["world_rss_mb"] and all(m > 0 for m in res["world_rss_mb"])
    assert res["agent_rss_mb_max"] > 0 and "robot RSS growth" in r.stdout
    # the anonymous part of each process's memory (what it allocated), beside its resident set: a part of it
    assert all(0 < p <= m for p, m in zip(res["world_anon_mb"], res["world_rss_mb"], strict=True))
    assert 0 < res["agent_anon_mb_max"] <= res["agent_rss_mb_max"] and "robot anonymous memory growth" in r.stdout


def test_bench_scale_smoke_runs_each_n_in_an_interpreter_of_its_own(cli, tmp_path):
    import sys

    out = tmp_path / "scale.json"
    args = ["bench", "--scale", "--scale-robots", "4,8", "--scale-seconds", "2", "--out", str(out), "--quiet"]
    r = cli.run(*args, "--scale-python", sys.executable)
    assert r.returncode == 0, r.stderr[-3000:]
    res = json.loads(out.read_text())
    assert res["python"] == sys.executable and [row["robots"] for row in res["rows"]] == [4, 8]
    for row in res["rows"]:
        assert row["completed"] and row["ticks"] == round(2 / 0.064) and row["peak_rss_mb"] > 0
        assert row["path"] == "batched" and row["us_per_robot_tick"] > 0
        assert row["commit"] is not None  # "" outside a checkout, else the commit (and +dirty)
    bad = cli.run("bench", "--scale", "--scale-python", str(tmp_path / "absent"))
    assert bad.returncode == 2 and "--scale-python" in bad.stderr
