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
import time

import pytest

from swarmsplit.tools.netlab.netfaults import in_ns
from tests.conftest import kill_tree, pid_alive, wait_until

pytestmark = pytest.mark.timeout(180)


@pytest.fixture
def two_hosts(hosts):
    return hosts.world_ns, hosts.agent_ns, hosts.world_ip


def _stop(*procs: subprocess.Popen) -> None:
    kill_tree([p.pid for p in procs])
    for p in procs:
        p.wait(timeout=10)


def test_world_and_robots_on_two_hosts_complete_a_run(two_hosts, tmp_path):
    world_ns, agent_ns, world_ip = two_hosts
    endpoint = f"tcp/{world_ip}:7447"
    out = tmp_path / "run"
    creds = tmp_path / "credentials"  # the world generates them; robot i's file is all its host needs
    world = in_ns(
        world_ns,
        "world",
        "--listen",
        endpoint,
        "--robots",
        "4",
        "--duration",
        "4",
        "--run-id",
        "twohost",
        "--out",
        str(out),
        "--quiet",
        "--no-record",
        "--credentials-dir",
        str(creds),
    )
    assert wait_until(lambda: (creds / "robot-3.json").exists(), timeout=30)
    agents = in_ns(
        agent_ns, "agent", "--ids", "0-3", "--run", "twohost", "--connect", endpoint, "--credentials-dir", str(creds)
    )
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
    world = in_ns(
        world_ns,
        "world",
        "--listen",
        endpoint,
        "--robots",
        "3",
        "--duration",
        "2000",
        "--run-id",
        "kill",
        "--out",
        str(tmp_path / "run"),
        "--quiet",
        "--credentials-dir",
        str(creds),
    )
    assert wait_until(lambda: (creds / "robot-2.json").exists(), timeout=30)
    agents = in_ns(
        agent_ns, "agent", "--ids", "0-2", "--run", "kill", "--connect", endpoint, "--credentials-dir", str(creds)
    )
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


def test_robots_placed_on_a_dask_worker_on_the_other_host_complete_a_run(hosts, tmp_path):
    pytest.importorskip("dask.distributed")
    scheduler = f"tcp://{hosts.agent_ip}:8786"
    sched = in_ns(
        hosts.agent_ns,
        "--host",
        hosts.agent_ip,
        "--port",
        "8786",
        "--no-dashboard",
        module="distributed.cli.dask_scheduler",
        log=subprocess.DEVNULL,
    )
    worker = in_ns(
        hosts.agent_ns,
        scheduler,
        "--nworkers",
        "1",
        "--nthreads",
        "1",
        "--no-dashboard",
        "--host",
        hosts.agent_ip,
        module="distributed.cli.dask_worker",
        log=subprocess.DEVNULL,
    )
    out = tmp_path / "run"
    try:
        world = None
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:  # the scheduler and its worker take a few seconds to come up
            check = in_ns(hosts.world_ns, "--check", "run", "--dask", scheduler, "--robots", "3")
            if check.wait(timeout=60) == 0:
                break
            time.sleep(1.0)
        world = in_ns(
            hosts.world_ns,
            "run",
            "--dask",
            scheduler,
            "--listen",
            f"tcp/{hosts.world_ip}:7447",
            "--robots",
            "3",
            "--duration",
            "3",
            "--out",
            str(out),
            "--quiet",
            "--no-record",
        )
        world.wait(timeout=120)
        assert world.returncode == 0, world.stderr.read().decode()[-3000:]
    finally:
        _stop(*[p for p in (world, worker, sched) if p is not None])
    s = json.loads((out / "summary.json").read_text())
    assert s["completed"] and s["missed_commands"] == 0
    assert {a["worker"].split("//")[1].split(":")[0] for a in s["agents"]} == {hosts.agent_ip}
