"""`swarmsplit explain` on a run made with robot processes: the run made again in one process with every robot's
view is the same run, bit for bit, and what it says of the run follows from the run's own record."""

from __future__ import annotations

import json
import os
import re
import signal
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import wait_until

pytestmark = pytest.mark.timeout(240)

SHORT = ("--duration", "30", "--set", "stimulus.t_on=3", "--set", "stimulus.t_off=9")


def test_explain_makes_a_distributed_run_again_bit_for_bit_and_tells_its_story(cli, tmp_path):
    first = tmp_path / "first"
    r = cli.run(
        "run", "--preset", "announced", "--seed", "4", *SHORT, "--no-record", "--quiet", "--out", str(first),
        timeout=180,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    cli.track_agents(first / "summary.json")
    r = cli.run("explain", str(first), "--quiet", timeout=180)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "warning" not in r.stderr  # the same code, the same machine: the replay is the run
    out = first / "explain"
    a, b = np.load(first / "trajectory.npz"), np.load(out / "trajectory.npz")
    assert all(np.array_equal(a[k], b[k]) for k in a.files)  # asking every robot for its view changed nothing
    s = json.loads((first / "summary.json").read_text())
    assert s["transport"] == "zenoh" and json.loads((out / "summary.json").read_text())["preset"] == s["preset"]
    lines = r.stdout.splitlines()
    assert lines[0].startswith(f"announced on paper, seed 4, 10 robots: {'SPLIT' if s['split'] else 'no split'}")
    assert f"stimulated robots {s['stimulated']}, stimulus 3-9 s" in r.stdout
    # each stimulated robot's recruits 1 s after t_on, as the summary counts them (itself included)
    for st, n in zip(s["stimulated"], s["recruits_after_t_on"], strict=True):
        led = re.search(rf"^robot {st}: 1 s after t_on it leads (\d+) robot", r.stdout, re.M)
        assert led and int(led.group(1)) == n - 1, r.stdout
    ends = re.search(r"a stimulated robot for (\d+) robots, in a loop for (\d+), at no leader for (\d+)", r.stdout)
    assert ends and sum(map(int, ends.groups())) == 10
    final = " + ".join(str(len(g)) for g in sorted(s["final_groups"], key=len, reverse=True))
    sizes = re.search(r"^groups at the end: (.*)$", r.stdout, re.M)
    assert sizes and re.sub(r" \[[^]]*\]", "", sizes.group(1)) == final
    assert (out / "explain.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out / "explain.md").read_text().count("\n") >= len(lines) - 3
    # a run is made again as it was: it takes no flag that would change it
    bad = cli.run("explain", str(first), "--seed", "3")
    assert bad.returncode == 2 and "takes no seed" in bad.stderr and "Traceback" not in bad.stderr


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("nope-dir",), "expected a run's directory or its summary.json"),
        (("--window", "30,20"), "--window"),
        (("--window", "a,b"), "expected two times in s"),
        (("--window", "500,600"), "starts after the run's end"),
        (("--robots", "500"), "up to 200"),
        (("--preset", "no_such_preset"), "no_such_preset"),
        (("--set", "controller.pairing.c_star=x"), "c_star"),
    ],
)
def test_explain_refuses_bad_input_in_one_line_and_runs_nothing(cli, tmp_path, args, message):
    r = cli.run("explain", *args, "--out", str(tmp_path / "x"))
    assert r.returncode == 2, r.stderr
    assert message in r.stderr and "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists()


def test_an_interrupted_explanation_says_so_and_exits_130(cli, tmp_path):
    out = tmp_path / "e"
    p = cli.start("explain", "--preset", "robust", "--out", str(out), "--quiet")
    # the run writes nothing but its directory until it ends: wait for that (the launch has begun), then for a second
    # of its CPU more (past its world's build, into the ticks; the bar is off), then interrupt it
    assert wait_until(lambda: p.poll() is None and out.is_dir(), timeout=60)
    began = cpu_seconds(p.pid)
    assert wait_until(lambda: p.poll() is None and cpu_seconds(p.pid) > began + 1.0, timeout=60)
    os.kill(p.pid, signal.SIGINT)
    _, err = p.communicate(timeout=30)
    assert p.returncode == 130, err
    assert "did not complete (interrupted by SIGINT)" in err.decode() and "Traceback" not in err.decode()
    s = json.loads((out / "summary.json").read_text())
    assert not s["completed"] and s["ticks"] < 1875
    assert not (out / "explain.png").exists()


def children(pid: int) -> list[int]:
    """The processes `pid` started and that still run (Linux: /proc/PID/task/*/children)."""
    out = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out += [int(c) for c in (task / "children").read_text().split()]
        except OSError:
            pass
    return out


def cpu_seconds(pid: int) -> float:
    """The CPU time a process has used (Linux: /proc/PID/stat), 0 once it is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


@pytest.mark.parametrize("inherited", ["default", "ignored"])
def test_an_interrupted_study_explanation_keeps_the_rows_it_made_and_exits_130(cli, tmp_path, inherited):
    import swarmsplit

    # none splits; 16 runs of 120 s, so that the interrupt below lands while the workers have runs left. "ignored":
    # started as a shell without job control starts `cmd &`, with SIGINT ignored; Python then raises no
    # KeyboardInterrupt, and the explanation went on to its end and exited 0 with nothing on stderr, as CI saw it
    short = {"run.duration_s": 120, "stimulus.t_on": 3, "stimulus.t_off": 9}
    swarmsplit.sweep(out=tmp_path / "s", grid={"preset": ["paper"]}, fix=short, seeds=16, jobs=1)
    ignore = (lambda: signal.signal(signal.SIGINT, signal.SIG_IGN)) if inherited == "ignored" else None
    p = cli.start("explain", str(tmp_path / "s"), "--quiet", "--jobs", "2", preexec_fn=ignore)
    # its two workers at work: their CPU time, not its own (it waits on them)
    assert wait_until(lambda: p.poll() is None and sum(map(cpu_seconds, children(p.pid))) > 4.0, timeout=60)
    workers = children(p.pid)
    os.kill(p.pid, signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert wait_until(lambda: not any(Path(f"/proc/{w}").exists() for w in workers), timeout=10)
    assert p.returncode == 130, err
    assert "interrupted" in err.decode() and "Traceback" not in err.decode()
    table = tmp_path / "s" / "explain" / "table.md"
    if table.exists():  # the interrupt came during a run made again: the rows before it are kept
        assert "(interrupted: " in table.read_text()
