"""Faults during a run: a robot process killed and restarted, and the real-time mode."""

from __future__ import annotations

import json
import math
import os
import signal
import time

import pytest

from bus_schema.zenoh_config import free_tcp_port
from tests.conftest import wait_until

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
    assert wait_until(lambda: (out / "run.rrd").exists(), timeout=30)
    time.sleep(2.0)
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
