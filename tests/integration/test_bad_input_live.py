"""Thousands of malformed messages on the world's and an agent's keys during a live run.

Access control is off here (`--insecure`) so that the garbage reaches the decoders: defence in depth.
With it on, an intruder cannot publish on these keys at all (tests/integration/test_security.py).
"""

from __future__ import annotations

import json
import math
import random
import socket
import time

import msgpack
import numpy as np
import pytest

from swarmsplit.bus_schema.keys import Keys
from swarmsplit.bus_schema.messages import SCHEMA_VERSION
from swarmsplit.runtime.zenoh_session import free_tcp_port, make_config
from tests.conftest import wait_until

pytestmark = pytest.mark.timeout(180)


def garbage(rng: random.Random, kind: str) -> bytes:
    choice = rng.randrange(7)
    if choice == 0:
        return rng.randbytes(rng.randrange(0, 200))
    if choice == 1:
        return msgpack.packb({"v": SCHEMA_VERSION, "k": kind, "id": 3, "tick": "x"})
    if choice == 2:
        return msgpack.packb(
            {
                "v": SCHEMA_VERSION,
                "k": kind,
                "id": 3,
                "tick": 5,
                "wl": math.nan,
                "wr": 0.0,
                "p": {"c": 0.0, "w": 0.0, "a": [1.0, 0.0], "b": [], "l": -1},
            }
        )
    if choice == 3:
        return msgpack.packb({"v": 999, "k": kind})
    if choice == 4:
        return msgpack.packb([[[[[]]]]] * 50)
    if choice == 5:  # robot 5's reply sent on robot 3's key: a spoof
        return msgpack.packb(
            {
                "v": SCHEMA_VERSION,
                "k": "tx",
                "id": 5,
                "tick": 5,
                "wl": 1e300,
                "wr": 0.0,
                "p": {"c": 0.0, "w": 0.0, "a": [1.0, 0.0], "b": [], "l": -1},
            }
        )
    return msgpack.packb({"v": SCHEMA_VERSION, "k": kind, "pk": [[1, math.inf, 0.0, 0, {}]] * 10})


def _listening(port: int) -> bool:
    try:
        socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
        return True
    except OSError:
        return False


def test_world_and_agents_survive_thousands_of_malformed_messages(cli, tmp_path):
    import zenoh

    port = free_tcp_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    out = tmp_path / "run"
    # realtime, so that the run lasts 12 s of wall time from the robots' joining whatever the machine's speed
    # (the flood below takes 4 s); and the robots start only once this test's session sees the world, so that
    # the run cannot begin (and end) while this process is still opening its session
    world = cli.start(
        "world",
        "--listen",
        endpoint,
        "--robots",
        "4",
        "--duration",
        "12",
        "--mode",
        "realtime",
        "--run-id",
        "fuzz",
        "--out",
        str(out),
        "--quiet",
        "--no-record",
        "--insecure",
    )
    agents = None
    keys = Keys("fuzz")
    session = None
    rng = random.Random(0)
    sent = 0
    try:
        assert wait_until(lambda: _listening(port), 60), "the world never listened on its endpoint"
        session = zenoh.open(make_config(mode="client", connect=[endpoint]))

        def tokens(key: str) -> int:
            return sum(r.ok is not None for r in session.liveliness().get(key, timeout=1.0))

        assert wait_until(lambda: tokens(keys.alive_world) == 1, 60), "the world's token never came"
        agents = cli.start("agent", "--ids", "0-3", "--run", "fuzz", "--connect", endpoint)
        # flood only once every robot is up: a message sent before they subscribe reaches no decoder
        assert wait_until(lambda: tokens(keys.alive_robots) == 4, 60), "the robots' tokens never came"
        # BLOCK: the flood is paced by the receivers, never dropped from a full queue before it reaches the
        # decoders under test (the count of rejections below is checked against what was sent)
        block = zenoh.CongestionControl.BLOCK
        pubs = [session.declare_publisher(k, congestion_control=block) for k in (keys.tx(3), keys.rx(2))]
        deadline = time.monotonic() + 4.0
        while time.monotonic() < deadline and sent < 6000:
            pubs[0].put(garbage(rng, "tx"))
            pubs[1].put(garbage(rng, "rx"))
            sent += 2
            if sent % 200 == 0:
                time.sleep(0.01)
        for p in pubs:
            p.undeclare()
    finally:
        if session is not None:
            session.close()
    assert world.poll() is None, "the run ended before the injection did: lengthen it"
    world.wait(timeout=120)
    agents.wait(timeout=20)
    _, err = agents.communicate()
    assert world.returncode == 0, world.stderr.read().decode()[-2000:]
    s = json.loads((out / "summary.json").read_text())
    assert s["completed"] and sent >= 2000
    assert s["rejected_messages"] >= 0.9 * sent / 2  # nearly every tx-key message arrived and was rejected
    assert s["robots_lost"] == []
    traj = np.load(out / "trajectory.npz")
    assert np.all(np.isfinite(traj["pose"])) and np.all(np.isfinite(traj["omega"]))
    assert wait_until(lambda: agents.poll() is not None, 5)
    assert agents.returncode == 0
    line = next(ln for ln in err.decode().splitlines() if ln.startswith("agent 2:"))
    assert int(line.split(",")[-1].split()[0]) >= 0.9 * sent / 2  # agent 2 rejected what came on its rx key


def test_a_robot_outside_the_worlds_robots_is_told_so_and_exits(cli, tmp_path):
    port = free_tcp_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    world = cli.start(
        "world",
        "--listen",
        endpoint,
        "--robots",
        "3",
        "--run-id",
        "ids",
        "--out",
        str(tmp_path / "run"),
        "--quiet",
        "--no-record",
        "--insecure",
    )
    assert wait_until(lambda: _listening(port), 60), "the world never listened on its endpoint"
    r = cli.run("agent", "--id", "3", "--run", "ids", "--connect", endpoint, "--idle-timeout-s", "50", timeout=60)
    assert r.returncode == 2, r.stderr
    assert "robot 3 is not in this run: its world runs 3 robots (ids 0-2)" in r.stderr
    assert world.poll() is None  # the world still waits for its own robots
