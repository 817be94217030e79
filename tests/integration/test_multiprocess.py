"""Real processes: the world and one OS process per robot on a loopback zenoh bus.

Every run picks a fresh OS-assigned port on 127.0.0.1, with multicast scouting off; every process
a test starts is stopped by its pid in teardown (the `cli` fixture), never by name.
"""

from __future__ import annotations

import json
import os
import platform
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from swarmsplit.tools.review.viewer import rerun_command
from swarmsplit.world.metrics import group_labels, groups_from_labels, recruits
from swarmsplit.world.scenario import load_scenario
from tests.conftest import pid_alive, wait_until

EPUCK = load_scenario(None).platform  # the paper's robot (Table 1), as the default scenario has it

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
    assert s["missed_commands"] == 0 and s["rejected_messages"] == 0 and s["late_replies"] == 0
    assert s["comms"]["sent"] == s["comms"]["delivered"] > 0
    assert s["bus_bytes"]["rx"] > s["bus_bytes"]["tx"] > 0
    assert traj["pose"].shape == (s["ticks"] + 1, 10, 3)
    verify_rrd(out / "run.rrd")
    assert "completed" in r.stdout and "final groups" in r.stdout


def test_a_distributed_run_across_the_stimulus_splits_equals_the_in_process_run_and_says_so_by_value(cli, tmp_path):
    # the paper's scenario with the preset that splits it (seed 0 splits 6-4); the same run in one process
    runs = {}
    for transport in ("zenoh", "inproc"):
        out = tmp_path / transport
        r = cli.run(
            "run",
            "--preset",
            "announced",
            "--seed",
            "0",
            "--no-record",
            "--quiet",
            "--transport",
            transport,
            "--out",
            str(out),
            timeout=240,
        )
        assert r.returncode == 0, r.stderr[-3000:]
        if transport == "zenoh":
            cli.track_agents(out / "summary.json")
        runs[transport] = load(out)
    (s, traj), (s_in, traj_in) = runs["zenoh"], runs["inproc"]
    for key in traj:
        assert np.array_equal(traj[key], traj_in[key]), key
    volatile = {
        "wall_s",
        "ticks_per_s",
        "realtime_factor",
        "agents",
        "transport",
        "inproc_path",  # which of the in-process paths ran
        "run_id",
        "bus_bytes",
        "robot_events",
        "provenance",  # the command line differs (--transport)
        "tick_wall_p50_ms",
        "tick_wall_max_ms",
    }
    assert {k: v for k, v in s.items() if k not in volatile} == {k: v for k, v in s_in.items() if k not in volatile}
    # and every reported value follows from the trajectory itself
    dt, t_on = s["dt"], s["stimulus_window"]["t_on"]
    assert s["split"] and all(s["split_checks"].values())
    assert s["final_groups"] == groups_from_labels(traj["labels"][-1]) and len(s["final_groups"]) == 2
    assert s["final_groups"] == groups_from_labels(group_labels(traj["pose"][-1, :, :2], EPUCK.board_range_m))
    apart = [len(set(lab[s["stimulated"]].tolist())) == 2 for lab in traj["labels"]]
    first_apart = len(apart) - apart[::-1].index(False)  # from this tick to the end, the two are apart
    assert s["split_time_s"] == pytest.approx(first_apart * dt) and t_on < s["split_time_s"] < 120.0
    assert s["mean_abs_omega_final"] == pytest.approx(np.abs(traj["omega"][-round(10 / dt) :]).mean())
    k_after = round((t_on + 1.0) / dt)
    assert s["recruits_after_t_on"] == recruits(traj["partner"][k_after], s["stimulated"])
    assert min(s["recruits_after_t_on"]) >= 2 and sum(s["recruits_after_t_on"]) <= 10
    assert s["missed_commands"] == 0 and s["late_replies"] == 0 and s["rejected_messages"] == 0
    assert s["collisions"] == s_in["collisions"] and s["contact_ticks"] >= s["collisions"] >= 0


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


def test_any_controller_runs_over_the_bus_as_in_one_process(cli, tmp_path):
    common = (
        "--robots",
        "6",
        "--duration",
        "5",
        "--seed",
        "3",
        "--no-record",
        "--quiet",
        "--set",
        "stimulus.t_on=2",
        "--set",
        "stimulus.t_off=4",
    )
    straight_preset = tmp_path / "straight.toml"
    straight_preset.write_text('name = "straight"\nrpm = 30.0\n')
    presets = {"flocking": "calibrated", "tests.integration.plain_controller:StraightAhead": str(straight_preset)}
    poses = {}
    for controller, preset in presets.items():
        for transport in ("zenoh", "inproc"):
            out = tmp_path / f"{controller.split(':')[-1]}-{transport}"
            r = cli.run(
                "run",
                *common,
                "--controller",
                controller,
                "--preset",
                preset,
                "--transport",
                transport,
                "--out",
                str(out),
            )
            assert r.returncode == 0, r.stderr[-3000:]
            if transport == "zenoh":
                cli.track_agents(out / "summary.json")
            s, traj = load(out)
            assert s["controller"] == controller
            poses[controller, transport] = traj
    for controller in ("flocking", "tests.integration.plain_controller:StraightAhead"):
        assert np.array_equal(poses[controller, "zenoh"]["pose"], poses[controller, "inproc"]["pose"])
    assert np.all(poses["flocking", "zenoh"]["partner"] == -1)  # flocking never pairs
    straight = poses["tests.integration.plain_controller:StraightAhead", "zenoh"]
    assert np.all(straight["omega"] == 0.0)  # the plug-in drove every robot straight ahead


def _start_long_run(cli, out: Path):
    p = cli.start("run", "--robots", "10", "--duration", "120", "--seed", "1", "--out", str(out), "--quiet")
    assert wait_until(lambda: len(children_of(p.pid)) == 10, timeout=30), p.stderr.read1(4000) if p.poll() else ""
    kids = children_of(p.pid)
    cli.extra_pids.extend(kids)
    # the recording is streamed tick by tick: once it has grown, the run has ticked for a while
    assert wait_until(lambda: (out / "run.rrd").exists() and (out / "run.rrd").stat().st_size > 200_000, timeout=60)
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
        (("run", "--robots", "0"), 2, "--robots: expected an integer >= 1, got 0"),
        (("run", "--loss", "2"), 2, "--loss: expected a number from 0 to 1, got 2"),
        (("run", "--preset", "nope"), 2, "preset 'nope'"),
        (("run", "--set", "nofield=1"), 2, "nofield"),
        (("run", "--scenario", "/nonexistent.toml"), 2, "no such file"),
        (("view", "/nonexistent-dir"), 2, "no recording"),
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
    r = cli.run(
        "run",
        "--robots",
        "10",
        "--duration",
        "10",
        "--loss",
        "0.9",
        "--latency-ms",
        "640",
        "--out",
        str(out),
        "--quiet",
        "--no-record",
    )
    assert r.returncode == 0, r.stderr[-3000:]
    cli.track_agents(out / "summary.json")
    s, traj = load(out)
    assert s["completed"] and s["missed_commands"] == 0
    c = s["comms"]
    assert abs(c["dropped"] / (c["sent"] - c["in_flight"]) - 0.9) < 0.02  # the loss is drawn as packets arrive
    assert c["sent"] == c["delivered"] + c["dropped"] + c["in_flight"]
    assert np.all(np.isfinite(traj["pose"]))


def test_a_run_is_made_again_from_its_summary_bit_for_bit(cli, tmp_path):
    first = tmp_path / "first"
    r = cli.run(
        "run",
        "--transport",
        "inproc",
        "--duration",
        "12",
        "--seed",
        "4",
        "--preset",
        "announced",
        "--set",
        "controller.weights.beta=4",
        "--set",
        "channel.loss=0.1",
        "--set",
        "stimulus.t_on=3",
        "--no-record",
        "--quiet",
        "--out",
        str(first),
    )
    assert r.returncode == 0, r.stderr[-2000:]
    s = json.loads((first / "summary.json").read_text())
    p = s["provenance"]
    assert p["versions"]["swarmsplit"] and p["versions"]["numpy"] and p["versions"]["eclipse-zenoh"]
    assert p["numerics"] == platform.machine() and p["cpu"]["numpy_simd"]
    assert p["environment"]["packages"]["numpy"] == np.__version__ and "matches_lock" in p["environment"]
    assert "--set controller.weights.beta=4" in p["command_line"] and p["commit"] is not None
    assert s["scenario_config"]["channel"]["loss"] == 0.1 and s["controller_config"]["weights"]["beta"] == 4.0
    again = tmp_path / "again"
    r = cli.run(
        "run",
        "--from",
        str(first / "summary.json"),
        "--transport",
        "inproc",
        "--quiet",
        "--no-record",
        "--out",
        str(again),
    )
    assert r.returncode == 0, r.stderr[-2000:]
    a, b = load(first)[1], load(again)[1]
    assert all(np.array_equal(a[k], b[k]) for k in a)
    assert (again / "scenario.toml").exists() and (again / "preset.toml").exists()
    assert "may differ" not in r.stderr  # the same code on the same class of machine: nothing to warn of
    # made on another class of machine (docs/architecture.md, "Determinism"): the replay says it may differ
    s["provenance"]["numerics"] = "aarch64"
    (tmp_path / "elsewhere.json").write_text(json.dumps(s))
    r = cli.run(
        "run",
        "--from",
        str(tmp_path / "elsewhere.json"),
        "--transport",
        "inproc",
        "--quiet",
        "--no-record",
        "--out",
        str(tmp_path / "elsewhere"),
    )
    assert r.returncode == 0, r.stderr[-2000:]
    assert f"made on aarch64, this machine is {platform.machine()}" in r.stderr
    bad = cli.run("run", "--from", str(first / "summary.json"), "--seed", "5", "--out", str(tmp_path / "x"))
    assert bad.returncode == 2 and "--from (from_summary) runs a run again as it was" in bad.stderr
    missing = cli.run("run", "--from", str(tmp_path / "nope.json"), "--out", str(tmp_path / "y"))
    assert missing.returncode == 2 and "no such file" in missing.stderr and "Traceback" not in missing.stderr
    at_root = cli.run("run", "--from", "/nope-swarmsplit-summary.json")  # no directory to name the rerun for
    assert at_root.returncode == 2 and "no such file" in at_root.stderr and "Traceback" not in at_root.stderr
