"""Faults during a run: a robot process killed, restarted or hung, robots that never join, and the real-time
mode."""

from __future__ import annotations

import json
import os
import signal
import socket
import time

import pytest

from swarmsplit.runtime.zenoh_session import free_tcp_port
from swarmsplit.world.links import SILENT_AFTER
from swarmsplit.world.scenario import load_scenario
from tests.conftest import wait_until

pytestmark = pytest.mark.timeout(180)
REALTIME_P50_MS, REALTIME_P99_MS = 1.0, 10.0  # docs/architecture.md, "The world loop"


def test_a_real_time_run_ticks_on_the_wall_clock_and_reports_its_tick_period_error(cli, tmp_path):
    out = tmp_path / "run"
    t0 = time.monotonic()
    r = cli.run(
        "run", "--mode", "realtime", "--robots", "4", "--duration", "3", "--out", str(out), "--quiet", "--no-record"
    )
    wall = time.monotonic() - t0
    assert r.returncode == 0, r.stderr[-2000:]
    cli.track_agents(out / "summary.json")
    s = json.loads((out / "summary.json").read_text())
    assert s["completed"] and s["mode"] == "realtime"
    assert wall >= 3.0 and 2.8 <= s["wall_s"] <= 6.0  # it waited for the clock
    # the bounds docs/architecture.md justifies ("The world loop"): what is left of a tick's period error once the
    # clock sleeps to absolute deadlines is the kernel's wake-up latency
    assert s["tick_period_error_p50_ms"] <= REALTIME_P50_MS and s["tick_period_error_p99_ms"] <= REALTIME_P99_MS
    assert s["late_replies"] == 0 and s["missed_commands"] == 0  # 4 robots answer well within a tick


def test_replies_after_the_reply_timeout_are_counted_late_one_by_one(cli, tmp_path):
    # every 10th tick each robot answers 0.3 s after its Rx, past the 0.2 s timeout, and its next reply is in time
    preset = tmp_path / "slow.toml"
    preset.write_text(f'name = "slow"\nevery = 10\npause_s = 0.3\nlog_dir = "{tmp_path}"\n')
    out = tmp_path / "run"
    slow = "tests.integration.plain_controller:SlowOnCue"
    r = cli.run(
        "run",
        "--robots",
        "3",
        "--duration",
        "3",
        "--controller",
        slow,
        "--preset",
        str(preset),
        "--set",
        "lockstep.reply_timeout_s=0.2",
        "--no-record",
        "--quiet",
        "--out",
        str(out),
    )
    assert r.returncode == 0, r.stderr[-2000:]
    cli.track_agents(out / "summary.json")
    s = json.loads((out / "summary.json").read_text())
    late = {i: (tmp_path / f"late-{i}.txt").read_text().split() for i in range(3)}
    assert all(ticks == ["9", "19", "29", "39"] for ticks in late.values())  # the ticks it answered late
    assert s["late_replies"] == sum(map(len, late.values())) == 12
    assert s["missed_by_robot"] == {str(i): len(late[i]) for i in range(3)} and s["missed_commands"] == 12
    assert s["tick_wall_max_ms"] >= 200.0 and s["watchdog_stops"] == 0


@pytest.mark.parametrize("restart", [False, True])
def test_a_killed_robot_is_stopped_by_its_watchdog_and_the_run_goes_on(cli, tmp_path, restart):
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    creds = tmp_path / "credentials"
    out = tmp_path / "run"
    world = cli.start(
        "world",
        "--listen",
        endpoint,
        "--robots",
        "3",
        "--duration",
        "8",
        "--mode",
        "realtime",
        "--run-id",
        "fault",
        "--out",
        str(out),
        "--quiet",
        "--credentials-dir",
        str(creds),
    )
    assert wait_until(lambda: (creds / "robot-2.json").exists(), timeout=30)

    def agent(i: int):
        return cli.start(
            "agent", "--id", str(i), "--run", "fault", "--connect", endpoint, "--credentials-dir", str(creds)
        )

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


class BusWatch:
    """The test's own session on an insecure run's bus: the newest tick the world has sent robot 0, and the
    ticks of robot 2's replies, as they happen (the test acts on what the bus shows, never on a sleep)."""

    def __init__(self, endpoint: str, run_id: str) -> None:
        from swarmsplit.bus_schema.keys import Keys
        from swarmsplit.bus_schema.messages import decode_rx, decode_tx
        from swarmsplit.runtime.zenoh_session import make_config, open_session

        keys = Keys(run_id)
        self.tick, self.replies_of_2 = -1, []
        self.bus = open_session(make_config(mode="client", connect=[endpoint]))
        self.bus.subscriber(keys.rx(0), lambda s: setattr(self, "tick", decode_rx(s.payload.to_bytes()).tick))
        self.bus.subscriber(keys.tx(2), lambda s: self.replies_of_2.append(decode_tx(s.payload.to_bytes()).tick))

    def close(self) -> None:
        self.bus.close()


def _fault_run(cli, tmp_path, fault: str) -> tuple[dict, dict]:
    """A lockstep run of 4 robot processes with robot 2 killed or hung (SIGSTOP, then SIGCONT) while the bus
    shows it: its summary, and the ticks at which the test acted."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    out, run_id = tmp_path / "run", f"fault-{fault}"
    # 200 s simulated: what the test waits for takes a few hundred ticks of the run's 3125
    world = cli.start(
        "world",
        "--listen",
        endpoint,
        "--robots",
        "4",
        "--duration",
        "200",
        "--seed",
        "1",
        "--run-id",
        run_id,
        "--insecure",
        "--quiet",
        "--no-record",
        "--out",
        str(out),
    )
    host, port = endpoint.removeprefix("tcp/").split(":")
    assert wait_until(lambda: _listening(host, int(port)), timeout=30)
    watch = BusWatch(endpoint, run_id)
    try:
        robots = {i: cli.start("agent", "--id", str(i), "--run", run_id, "--connect", endpoint) for i in range(4)}
        assert wait_until(lambda: watch.tick >= 30, timeout=60), "the run did not start"
        at = {"fault": watch.tick}
        os.kill(robots[2].pid, signal.SIGKILL if fault == "kill" else signal.SIGSTOP)
        # the world waits SILENT_AFTER reply timeouts for it at most, then goes on without it
        stall_s = SILENT_AFTER * load_scenario(None).lockstep.reply_timeout_s
        assert wait_until(lambda: watch.tick >= at["fault"] + SILENT_AFTER + 50, timeout=stall_s + 15), "stalled"
        at["going_on"] = watch.tick
        at["last_reply"] = max(watch.replies_of_2)  # its last answer before the fault took hold
        if fault == "hang":
            os.kill(robots[2].pid, signal.SIGCONT)
            assert wait_until(lambda: any(t > at["going_on"] for t in watch.replies_of_2), timeout=30)
            at["answering"] = watch.tick
        assert world.wait(timeout=120) == 0, world.stderr.read().decode()[-2000:]
    finally:
        watch.close()
    for p in robots.values():
        p.wait(timeout=10)
    return json.loads((out / "summary.json").read_text()), at


@pytest.mark.parametrize("fault", ["kill", "hang"])
def test_a_robot_killed_or_hung_in_a_lockstep_run_is_waited_for_no_longer_and_the_run_completes(cli, tmp_path, fault):
    s, at = _fault_run(cli, tmp_path, fault)
    timeout_ms = 1000 * load_scenario(None).lockstep.reply_timeout_s
    assert s["completed"] and s["ticks"] == round(200 / 0.064) and set(s["missed_by_robot"]) == {"2"}
    assert s["watchdog_stops"] == 1  # its motors were stopped while it said nothing
    missed = s["missed_by_robot"]["2"]
    events = [(e["id"], e["event"]) for e in s["robot_events"]]
    if fault == "kill":
        # its liveliness token went with it: not waited for from its leaving, never back
        assert (2, "left") in events and s["robots_lost"] == [2]
        left = next(e["tick"] for e in s["robot_events"] if e["event"] == "left")
        assert s["ticks"] - left - 1 <= missed <= s["ticks"] - left  # its token may go in the tick it last answered
    else:
        # alive but silent: the world waited a reply timeout for each of SILENT_AFTER ticks (its longest tick
        # shows it), then no more; once continued the robot answers again and is awaited again
        assert (2, "left") not in events and s["robots_lost"] == []
        assert s["tick_wall_max_ms"] >= 0.9 * timeout_ms
        silent = next(e["tick"] for e in s["robot_events"] if e["event"] == "silent")
        back = next(e["tick"] for e in s["robot_events"] if e["event"] == "answering")
        # its first miss is the tick after its last answer (the bus's tick when the test acted runs a few behind the
        # world, so that tick bounds it only from below)
        assert at["fault"] <= silent - SILENT_AFTER + 1 == at["last_reply"] + 1
        assert at["going_on"] < back <= at["answering"] + 1
        # every tick from its first miss to its return (its reply in the tick of its late one may still count)
        assert back - (silent - SILENT_AFTER + 1) - 1 <= missed <= back - (silent - SILENT_AFTER + 1)
    assert wait_until(lambda: all(p.poll() is not None for p in cli.procs[1:]), timeout=10)


def test_robots_that_never_join_are_named_when_the_join_times_out(cli, tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    out = tmp_path / "run"
    world = cli.start(
        "world",
        "--listen",
        endpoint,
        "--robots",
        "3",
        "--run-id",
        "few",
        "--insecure",
        "--quiet",
        "--set",
        "lockstep.join_timeout_s=4",
        "--out",
        str(out),
    )
    host, port = endpoint.removeprefix("tcp/").split(":")
    assert wait_until(lambda: _listening(host, int(port)), timeout=30)
    agent = cli.start("agent", "--id", "1", "--run", "few", "--connect", endpoint)
    assert world.wait(timeout=60) == 1, agent.stderr.read1(2000)
    err = world.stderr.read().decode()
    assert "robots [0, 2] did not join within 4 s" in err and "Traceback" not in err
    s = json.loads((out / "summary.json").read_text())
    assert not s["completed"] and "robots [0, 2] did not join" in s["reason"] and s["ticks"] == 0
