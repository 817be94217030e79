"""A seconds-long smoke of `swarmsplit bench` (benchmarks are never timed tests)."""

from __future__ import annotations

import json

import pytest

pytestmark = pytest.mark.timeout(240)


def test_bench_smoke_measures_system_floor_and_world_scaling(cli, tmp_path):
    out = tmp_path / "bench.json"
    r = cli.run("bench", "--robots", "3", "--ticks", "15", "--warmup", "3", "--repeats", "1",
                "--world-scaling", "10,50", "--out", str(out), "--quiet")  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    res = json.loads(out.read_text())
    (s,) = res["system"]
    (f,) = res["floor"]
    assert s["robots"] == f["robots"] == 3 and s["ticks"] == 15
    assert s["missed"] == 0 and f["missed"] == 0
    assert s["ticks_per_s"] > 0 and s["ratio_to_floor"] > 0 and s["floor_tick_ms"] == f["tick_ms"]
    assert s["agent_peak_rss_mb_max"] > 0 and s["world_peak_rss_mb"] > 0
    assert s["rx_bytes"] > 0 and s["tx_bytes"] > 0
    assert s["world_alone_ms"] > 0 and s["floor_plus_world_ms"] == s["floor_tick_ms"] + s["world_alone_ms"]
    assert s["floor_plus_world_realtime_factor"] == pytest.approx(64.0 / s["floor_plus_world_ms"])
    assert s["floor_plus_world_realtime_factor"] < f["realtime_factor"]  # the floor alone is faster
    assert [w["robots"] for w in res["world_scaling"]] == [10, 50]
    assert all(w["packets_per_tick"] > 0 for w in res["world_scaling"])
    assert "ratio to floor" in r.stdout and "floor + world alone" in r.stdout


def test_an_agent_process_imports_neither_rerun_nor_numpy():
    import subprocess
    import sys

    code = "import sys, agents.process; print(sorted(m for m in ('rerun', 'numpy', 'matplotlib') if m in sys.modules))"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"


def test_medians_of_an_even_number_of_runs_keep_counts_as_integers():
    from tools.bench import _median_row

    rows = [{"robots": 10, "missed": 0, "tick_ms": 4.0}, {"robots": 10, "missed": 2, "tick_ms": 5.0}]
    out = _median_row(rows)
    assert out == {"robots": 10, "missed": 0, "tick_ms": 4.5} and type(out["robots"]) is int


def test_the_profiling_tools_run_and_report_what_they_measure():
    from tools.profile_world import agent_breakdown, profile_agent, profile_world, world_breakdown

    out = world_breakdown(80, 2)
    assert out.startswith("80 robots") and "board model" in out and "RxBatch.encode" in out
    assert "us per agent and tick" in profile_agent(10, 3)
    assert "function calls" in profile_world(80, 2)
    rows = [line.rsplit(None, 2)[:2] for line in agent_breakdown(10, 3, repeats=2).splitlines()[1:]]
    parts = {name.strip(): float(us) for name, us in rows}
    assert set(parts) == {"decode_rx", "of which msgpack.unpackb", "of which bearing blocks", "Controller.step",
                          "encode (Tx)"}  # fmt: skip
    assert all(us > 0 for us in parts.values()) and parts["of which msgpack.unpackb"] < parts["decode_rx"]


def test_perf_samples_are_split_by_process_and_library():
    from tools.profile_world import split_samples

    lines = [
        "  100  7f00 (/usr/lib/libpython3.11.so.1.0)",  # the world's interpreter
        "  100  7f01 (/venv/numpy/_core/_multiarray_umath.cpython-311-x86_64-linux-gnu.so)",
        "  201  ffff ([kernel.kallsyms])",  # an agent in the kernel
        "  202  7f02 (/venv/zenoh/zenoh.abi3.so)",
        "  202  7f03 (/venv/msgpack/_cmsgpack.cpython-311-x86_64-linux-gnu.so)",
        "    0  ffff ([kernel.kallsyms])",  # idle
        "  999  7f04 (/usr/lib/x86_64-linux-gnu/libc.so.6)",  # another process
        "garbage",
    ]
    assert split_samples(lines, world_pid=100, agent_pids={201, 202}) == {
        ("world", "Python interpreter and C modules"): 1,
        ("world", "numpy"): 1,
        ("agents", "kernel"): 1,
        ("agents", "zenoh"): 1,
        ("agents", "Python interpreter and C modules"): 1,
        ("idle", ""): 1,
        ("other", "libc, libm"): 1,
    }
