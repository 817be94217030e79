"""An existing router carries the bus: the world and the robots both connect to it.

zenohd is not installable from this machine's registries; a zenoh-python process in router mode
speaks the same protocol and stands in for it.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from swarmsplit.runtime.zenoh_session import free_tcp_port
from tests.conftest import wait_until

pytestmark = pytest.mark.timeout(120)

ROUTER = """
import sys, threading, signal, zenoh
from swarmsplit.runtime.zenoh_session import make_config
s = zenoh.open(make_config(mode="router", listen=[sys.argv[1]]))
print("ready", flush=True)
stop = threading.Event()
signal.signal(signal.SIGTERM, lambda *_: stop.set())
stop.wait(100)
s.close()
"""


def test_world_and_robots_run_through_an_existing_router(cli, tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    router = subprocess.Popen(
        [sys.executable, "-c", ROUTER, endpoint],
        stdout=subprocess.PIPE,
        stdin=subprocess.DEVNULL,
        start_new_session=True,
    )
    cli.extra_pids.append(router.pid)
    try:
        assert router.stdout.readline().strip() == b"ready"
        out = tmp_path / "run"
        world = cli.start(
            "world",
            "--connect",
            endpoint,
            "--robots",
            "3",
            "--duration",
            "3",
            "--run-id",
            "ext",
            "--out",
            str(out),
            "--quiet",
            "--no-record",
        )
        agents = cli.start("agent", "--ids", "0-2", "--run", "ext", "--connect", endpoint)
        world.wait(timeout=60)
        agents.wait(timeout=20)
        assert world.returncode == 0, world.stderr.read().decode()[-2000:]
        s = json.loads((out / "summary.json").read_text())
        assert s["completed"] and s["missed_commands"] == 0
        assert wait_until(lambda: agents.poll() is not None, 5) and agents.returncode == 0
    finally:
        router.terminate()
        router.wait(timeout=10)
