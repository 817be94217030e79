"""Two hosts made of network namespaces joined by a veth pair: the world on one, the robots on the other.

The test creates its own namespaces (and only uses those), gives them namespace-local addresses,
and deletes them afterwards. Where namespaces cannot be created it is skipped with the reason, or fails
under SWARMSPLIT_REQUIRE_SYSTEM=1 (as in CI).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import uuid

import pytest

from tests.conftest import kill_tree, pid_alive, require, wait_until

pytestmark = pytest.mark.timeout(180)


def _ip(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=20)


def _netns_unavailable() -> str | None:
    if sys.platform != "linux":
        return "network namespaces need Linux"
    probe = f"ssprobe{uuid.uuid4().hex[:6]}"
    try:
        r = _ip("netns", "add", probe)
    except FileNotFoundError:
        return "the ip command (iproute2) is not installed"
    if r.returncode != 0:
        return f"cannot create a network namespace here: {r.stderr.strip()}"
    _ip("netns", "del", probe)
    return None


@pytest.fixture
def two_hosts():
    reason = _netns_unavailable()
    require(reason is None, str(reason))
    tag = uuid.uuid4().hex[:6]
    world_ns, agent_ns = f"ssw{tag}", f"ssa{tag}"
    veth_w, veth_a = f"vw{tag}", f"va{tag}"
    octet = int(tag[:2], 16) % 250 + 1
    world_ip, agent_ip = f"10.213.{octet}.1", f"10.213.{octet}.2"
    steps = [
        ("netns", "add", world_ns), ("netns", "add", agent_ns),
        ("link", "add", veth_w, "type", "veth", "peer", "name", veth_a),
        ("link", "set", veth_w, "netns", world_ns), ("link", "set", veth_a, "netns", agent_ns),
        ("-n", world_ns, "addr", "add", f"{world_ip}/30", "dev", veth_w),
        ("-n", agent_ns, "addr", "add", f"{agent_ip}/30", "dev", veth_a),
        ("-n", world_ns, "link", "set", veth_w, "up"), ("-n", agent_ns, "link", "set", veth_a, "up"),
        ("-n", world_ns, "link", "set", "lo", "up"), ("-n", agent_ns, "link", "set", "lo", "up"),
    ]  # fmt: skip
    try:
        for step in steps:
            r = _ip(*step)
            assert r.returncode == 0, f"ip {' '.join(step)}: {r.stderr}"
        yield world_ns, agent_ns, world_ip
    finally:
        _ip("netns", "del", world_ns)
        _ip("netns", "del", agent_ns)


def _in_ns(ns: str, *args: str) -> subprocess.Popen:
    return subprocess.Popen(
        ["ip", "netns", "exec", ns, sys.executable, "-m", "tools.cli", *args],
        stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True,
        cwd=os.getcwd(),
    )  # fmt: skip


def _stop(*procs: subprocess.Popen) -> None:
    kill_tree([p.pid for p in procs])
    for p in procs:
        p.wait(timeout=10)


def test_world_and_robots_on_two_hosts_complete_a_run(two_hosts, tmp_path):
    world_ns, agent_ns, world_ip = two_hosts
    endpoint = f"tcp/{world_ip}:7447"
    out = tmp_path / "run"
    creds = tmp_path / "credentials"  # the world generates them; robot i's file is all its host needs
    world = _in_ns(world_ns, "world", "--listen", endpoint, "--robots", "4", "--duration", "4", "--run-id", "twohost",
                   "--out", str(out), "--quiet", "--no-record", "--credentials-dir", str(creds))  # fmt: skip
    assert wait_until(lambda: (creds / "robot-3.json").exists(), timeout=30)
    agents = _in_ns(agent_ns, "agent", "--ids", "0-3", "--run", "twohost", "--connect", endpoint,
                    "--credentials-dir", str(creds))  # fmt: skip
    try:
        world.wait(timeout=90)
        agents.wait(timeout=20)
    finally:
        _stop(world, agents)
    assert world.returncode == 0, world.stderr.read().decode()[-3000:]
    s = json.loads((out / "summary.json").read_text())
    assert s["completed"] and s["missed_commands"] == 0 and s["robots"] == 4
    assert agents.returncode == 0


def test_robots_on_another_host_exit_within_3_s_when_the_world_is_killed(two_hosts, tmp_path):
    world_ns, agent_ns, world_ip = two_hosts
    endpoint = f"tcp/{world_ip}:7447"
    creds = tmp_path / "credentials"
    rrd = tmp_path / "run" / "run.rrd"
    world = _in_ns(world_ns, "world", "--listen", endpoint, "--robots", "3", "--duration", "2000", "--run-id", "kill",
                   "--out", str(tmp_path / "run"), "--quiet", "--credentials-dir", str(creds))  # fmt: skip
    assert wait_until(lambda: (creds / "robot-2.json").exists(), timeout=30)
    agents = _in_ns(agent_ns, "agent", "--ids", "0-2", "--run", "kill", "--connect", endpoint,
                    "--credentials-dir", str(creds))  # fmt: skip
    try:
        # the recording streams tick by tick: grown, the run is under way
        assert wait_until(lambda: rrd.exists() and rrd.stat().st_size > 60_000, timeout=60)
        assert agents.poll() is None
        os.kill(world.pid, signal.SIGKILL)
        world.wait(timeout=10)
        t0 = time.monotonic()
        agents.wait(timeout=10)
        assert time.monotonic() - t0 <= 3.0
        assert not pid_alive(agents.pid)
    finally:
        _stop(world, agents)
