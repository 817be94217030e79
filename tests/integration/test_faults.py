"""Faults during a run: a robot process killed, restarted or hung, robots that never join, and the real-time
mode."""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import time
from pathlib import Path

import pytest

from support.zenoh_session import free_tcp_port
from tests.conftest import pid_alive, wait_until
from tests.integration.test_multiprocess import children_of
from world.links import SILENT_AFTER
from world.scenario import load_scenario

pytestmark = pytest.mark.timeout(180)


def test_a_real_time_run_ticks_on_the_wall_clock_and_reports_its_tick_period_error(cli, tmp_path):
    out = tmp_path / "run"
    t0 = time.monotonic()
    r = cli.run("run", "--mode", "realtime", "--robots", "4", "--duration", "3", "--out", str(out), "--quiet",
                "--no-record")  # fmt: skip
    wall = time.monotonic() - t0
    assert r.returncode == 0, r.stderr[-2000:]
    cli.track_agents(out / "summary.json")
    s = json.loads((out / "summary.json").read_text())
    assert s["completed"] and s["mode"] == "realtime"
    assert wall >= 3.0 and 2.8 <= s["wall_s"] <= 6.0  # it waited for the clock
    for k in ("tick_period_error_p50_ms", "tick_period_error_p99_ms", "tick_period_error_max_ms"):
        assert math.isfinite(s[k]) and s[k] >= 0
    assert "late_replies" in s and "missed_commands" in s


@pytest.mark.parametrize("restart", [False, True])
def test_a_killed_robot_is_stopped_by_its_watchdog_and_the_run_goes_on(cli, tmp_path, restart):
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    creds = tmp_path / "credentials"
    out = tmp_path / "run"
    world = cli.start("world", "--listen", endpoint, "--robots", "3", "--duration", "8", "--mode", "realtime",
                      "--run-id", "fault", "--out", str(out), "--quiet", "--credentials-dir", str(creds))  # fmt: skip
    assert wait_until(lambda: (creds / "robot-2.json").exists(), timeout=30)

    def agent(i: int):
        return cli.start("agent", "--id", str(i), "--run", "fault", "--connect", endpoint,
                         "--credentials-dir", str(creds))  # fmt: skip

    agents = {i: agent(i) for i in range(3)}
    # the recording streams tick by tick: a grown file is a run under way (3 robots, about 1 s in)
    assert wait_until(lambda: (out / "run.rrd").exists() and (out / "run.rrd").stat().st_size > 60_000, timeout=30)
    os.kill(agents[1].pid, signal.SIGKILL)
    agents[1].wait(timeout=10)
    if restart:
        time.sleep(1.5)
        agents[1] = agent(1)
    world.wait(timeout=60)
    assert world.returncode == 0, world.stderr.read().decode()[-2000:]
    s = json.loads((out / "summary.json").read_text())
    assert s["completed"]
    events = [(e["id"], e["event"]) for e in s["robot_events"]]
    assert (1, "left") in events
    assert s["missed_by_robot"].get("1", 0) > 0 and s["watchdog_stops"] >= 1
    assert "0" not in s["missed_by_robot"] or s["missed_by_robot"]["0"] < s["missed_by_robot"]["1"]
    if restart:
        assert events.count((1, "joined")) == 2 and s["robots_lost"] == []
    else:
        assert s["robots_lost"] == [1]
    for p in agents.values():
        p.wait(timeout=10)


def _listening(host: str, port: int) -> bool:
    with socket.socket() as sock:
        return sock.connect_ex((host, port)) == 0


def _agents_of(run_pid: int, n: int) -> list[int]:
    assert wait_until(lambda: len(children_of(run_pid)) == n, timeout=30)
    return children_of(run_pid)


def _id_of(pid: int) -> int:
    args = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    return int(args[args.index(b"--id") + 1])


@pytest.mark.parametrize("fault", ["kill", "hang"])
def test_a_robot_killed_or_hung_in_a_lockstep_run_is_waited_for_no_longer_and_the_run_completes(cli, tmp_path, fault):
    out = tmp_path / "run"
    # 60 s simulated, a few seconds of ticking: the hung robot's stall and its return both land inside the run
    run = cli.start("run", "--robots", "4", "--duration", "60", "--seed", "1", "--out", str(out), "--quiet")
    kids = _agents_of(run.pid, 4)
    cli.extra_pids.extend(kids)
    victim = next(k for k in kids if _id_of(k) == 2)
    assert wait_until(lambda: (out / "run.rrd").exists() and (out / "run.rrd").stat().st_size > 60_000, timeout=30)
    if fault == "kill":
        os.kill(victim, signal.SIGKILL)
    else:
        os.kill(victim, signal.SIGSTOP)  # hung: alive (its liveliness token stays) but silent
        # the world waits one reply timeout a tick for SILENT_AFTER ticks (nothing outside the world shows it:
        # the recording's file grows in flushes, during the stall too), then stops waiting: the run goes on
        time.sleep(SILENT_AFTER * load_scenario(None).lockstep.reply_timeout_s + 0.5)
        stalled_at = (out / "run.rrd").stat().st_size
        assert wait_until(lambda: (out / "run.rrd").stat().st_size > stalled_at + 100_000, timeout=30)
        os.kill(victim, signal.SIGCONT)
    assert run.wait(timeout=90) == 0, run.stderr.read().decode()[-2000:]
    s = json.loads((out / "summary.json").read_text())
    assert s["completed"] and s["ticks"] == round(60 / 0.064)
    assert s["missed_by_robot"].get("2", 0) >= 3 and set(s["missed_by_robot"]) == {"2"}
    assert s["watchdog_stops"] >= 1  # its motors were stopped while it said nothing
    events = [(e["id"], e["event"]) for e in s["robot_events"]]
    if fault == "kill":
        assert (2, "left") in events and s["robots_lost"] == [2]
    else:
        assert (2, "left") not in events and s["robots_lost"] == []
        assert s["missed_by_robot"]["2"] < s["ticks"] // 2  # it answered again once continued
    assert wait_until(lambda: not any(pid_alive(k) for k in kids), timeout=10)


def test_robots_that_never_join_are_named_when_the_join_times_out(cli, tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    out = tmp_path / "run"
    world = cli.start("world", "--listen", endpoint, "--robots", "3", "--run-id", "few", "--insecure", "--quiet",
                      "--set", "lockstep.join_timeout_s=4", "--out", str(out))  # fmt: skip
    host, port = endpoint.removeprefix("tcp/").split(":")
    assert wait_until(lambda: _listening(host, int(port)), timeout=30)
    agent = cli.start("agent", "--id", "1", "--run", "few", "--connect", endpoint)
    assert world.wait(timeout=60) == 1, agent.stderr.read1(2000)
    err = world.stderr.read().decode()
    assert "robots [0, 2] did not join within 4 s" in err and "Traceback" not in err
    s = json.loads((out / "summary.json").read_text())
    assert not s["completed"] and "robots [0, 2] did not join" in s["reason"] and s["ticks"] == 0
