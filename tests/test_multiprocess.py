"""Real processes: the world and one OS process per robot on a loopback zenoh bus.

Every run picks a fresh OS-assigned port on 127.0.0.1, with multicast scouting off; every process
a test starts is stopped by its pid in teardown (the `cli` fixture), never by name.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import pid_alive, wait_until
from tools.viewer import rerun_command

pytestmark = pytest.mark.timeout(240)


def verify_rrd(path: Path) -> None:
    r = subprocess.run([*rerun_command(), "rrd", "verify", str(path)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr


def children_of(pid: int) -> list[int]:
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return []
    return [int(x) for x in text.split()]


def load(out: Path) -> tuple[dict, dict]:
    summary = json.loads((out / "summary.json").read_text())
    traj = dict(np.load(out / "trajectory.npz"))
    return summary, traj


def test_ten_robot_processes_complete_a_run_and_leave_valid_outputs(cli, tmp_path):
    out = tmp_path / "run"
    r = cli.run("run", "--robots", "10", "--duration", "6", "--seed", "2", "--out", str(out), "--quiet")
    assert r.returncode == 0, r.stderr[-3000:]
    pids = cli.track_agents(out / "summary.json")
    s, traj = load(out)
    assert s["completed"] and s["ticks"] == round(6 / 0.064) and s["robots"] == 10
    assert s["transport"] == "zenoh" and s["mode"] == "lockstep"
    assert len(set(pids)) == 10 and os.getpid() not in pids
    assert [a["id"] for a in s["agents"]] == list(range(10))
    assert all(a["exit_code"] == 0 for a in s["agents"]), s["agents"]
    assert not any(pid_alive(p) for p in pids)
    assert s["missed_commands"] == 0 and s["rejected_messages"] == 0
    assert s["comms"]["sent"] == s["comms"]["delivered"] > 0
    for key in (
        "schema",
        "seed",
        "preset",
        "duration_s",
        "polarization_at_stimulus",
        "groups_at_stimulus",
        "final_groups",
        "final_group_polarization",
        "split",
        "split_time_s",
        "mean_abs_omega_final",
        "collisions",
        "wall_s",
        "ticks_per_s",
        "realtime_factor",
    ):
        assert key in s
    assert traj["pose"].shape == (s["ticks"] + 1, 10, 3)
    verify_rrd(out / "run.rrd")
    assert "completed" in r.stdout and "final groups" in r.stdout


def test_distributed_runs_repeat_exactly_and_equal_the_in_process_transport(cli, tmp_path):
    common = ("--robots", "10", "--duration", "5", "--seed", "11", "--no-record", "--quiet")
    poses = {}
    for name, transport in (("zenoh-a", "zenoh"), ("zenoh-b", "zenoh"), ("inproc", "inproc")):
        out = tmp_path / name
        r = cli.run("run", *common, "--transport", transport, "--out", str(out))
        assert r.returncode == 0, r.stderr[-3000:]
        if transport == "zenoh":
            cli.track_agents(out / "summary.json")
        s, traj = load(out)
        assert s["missed_commands"] == 0
        poses[name] = traj["pose"]
    assert np.array_equal(poses["zenoh-a"], poses["zenoh-b"])
    assert np.array_equal(poses["zenoh-a"], poses["inproc"])


def test_the_re_pairing_call_travels_between_processes_as_in_one_process(cli, tmp_path):
    common = ("--robots", "10", "--duration", "5", "--seed", "3", "--no-record", "--quiet",
              "--set", "stimulus.t_on=2", "--set", "stimulus.t_off=4")  # fmt: skip
    call = ("--set", "controller.pairing.repair_on_onset=true")
    poses = {}
    for name, transport, extra in (("zenoh", "zenoh", call), ("inproc", "inproc", call), ("no-call", "inproc", ())):
        out = tmp_path / name
        r = cli.run("run", *common, *extra, "--transport", transport, "--out", str(out))
        assert r.returncode == 0, r.stderr[-3000:]
        if transport == "zenoh":
            cli.track_agents(out / "summary.json")
        poses[name] = load(out)[1]["pose"]
    assert np.array_equal(poses["zenoh"], poses["inproc"])  # the epoch crossed the bus exactly
    assert not np.array_equal(poses["inproc"], poses["no-call"])  # and the call changed the run


def _start_long_run(cli, out: Path):
    p = cli.start("run", "--robots", "10", "--duration", "120", "--seed", "1", "--out", str(out), "--quiet")
    assert wait_until(lambda: len(children_of(p.pid)) == 10, timeout=30), p.stderr.read1(4000) if p.poll() else ""
    kids = children_of(p.pid)
    cli.extra_pids.extend(kids)
    assert wait_until(lambda: (out / "run.rrd").exists() and (out / "run.rrd").stat().st_size > 0, timeout=30)
    time.sleep(1.0)  # let it tick for a while
    return p, kids


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_interrupting_a_run_stops_every_child_and_keeps_valid_partial_outputs(cli, tmp_path, sig):
    out = tmp_path / "run"
    p, kids = _start_long_run(cli, out)
    os.kill(p.pid, sig)
    p.wait(timeout=20)
    assert p.returncode == 130
    assert wait_until(lambda: not any(pid_alive(k) for k in kids), timeout=5)
    s, _ = load(out)
    assert not s["completed"] and "interrupted" in s["reason"] and 0 < s["ticks"] < 1875
    verify_rrd(out / "run.rrd")


def test_when_the_world_is_killed_every_robot_process_exits_within_3_s(cli, tmp_path):
    p, kids = _start_long_run(cli, tmp_path / "run")
    os.kill(p.pid, signal.SIGKILL)
    p.wait(timeout=5)
    t0 = time.monotonic()
    assert wait_until(lambda: not any(pid_alive(k) for k in kids), timeout=3.0)
    assert time.monotonic() - t0 <= 3.0


@pytest.mark.parametrize(
    "args, code, message",
    [
        (("run", "--robots", "0"), 2, "run.robots"),
        (("run", "--loss", "2"), 2, "channel.loss"),
        (("run", "--preset", "nope"), 2, "preset 'nope'"),
        (("run", "--set", "nofield=1"), 2, "nofield"),
        (("run", "--scenario", "/nonexistent.toml"), 2, "no such file"),
        (("view", "/nonexistent-dir"), 1, "no recording"),
        (("world", "--listen", "tcp/203.0.113.300:1"), 1, "cannot open the world's zenoh session"),
    ],
)
def test_bad_input_gives_a_clear_error_and_starts_nothing(cli, tmp_path, args, code, message):
    r = cli.run(*args, "--out", str(tmp_path / "x")) if args[0] in ("run", "world") else cli.run(*args)
    assert r.returncode == code
    assert message in r.stderr
    assert "Traceback" not in r.stderr


def test_a_run_with_90_percent_loss_and_10_ticks_of_latency_finishes_and_writes_its_summary(cli, tmp_path):
    out = tmp_path / "run"
    r = cli.run("run", "--robots", "10", "--duration", "10", "--loss", "0.9", "--latency-ms", "640",
                "--out", str(out), "--quiet", "--no-record")  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    cli.track_agents(out / "summary.json")
    s, traj = load(out)
    assert s["completed"] and s["missed_commands"] == 0
    c = s["comms"]
    assert abs(c["dropped"] / c["sent"] - 0.9) < 0.02
    assert c["sent"] == c["delivered"] + c["dropped"] + c["in_flight"]
    assert np.all(np.isfinite(traj["pose"]))
