"""The userspace TCP proxy that stands in for netem: bytes arrive whole, in order, and late by what it adds."""

from __future__ import annotations

import random
import socket
import subprocess
import sys
import time

import pytest

from swarmsplit.runtime.zenoh_session import free_tcp_port
from swarmsplit.tools.netlab.netproxy import Impairment
from tests.conftest import kill_tree, wait_until

pytestmark = pytest.mark.timeout(60)


def _echo_server(port: int) -> subprocess.Popen:
    code = (
        "import socket, threading\n"
        f"s = socket.create_server(('127.0.0.1', {port}))\n"
        "def echo(c):\n"
        "    while (d := c.recv(65536)):\n"
        "        c.sendall(d)\n"
        "while True:\n"
        "    threading.Thread(target=echo, args=(s.accept()[0],), daemon=True).start()\n"
    )
    return subprocess.Popen([sys.executable, "-c", code])


def _round_trip(port: int, payload: bytes) -> tuple[bytes, float]:
    with socket.create_connection(("127.0.0.1", port), timeout=10) as c:
        t0 = time.monotonic()
        c.sendall(payload)
        got = b""
        while len(got) < len(payload):
            got += c.recv(65536)
        return got, time.monotonic() - t0


def test_the_proxy_delays_each_way_and_keeps_the_stream_whole_and_in_order():
    back, front = free_tcp_port(), free_tcp_port()
    echo = _echo_server(back)
    impair = ["--delay-ms", "50", "--jitter-ms", "20", "--loss", "0.2"]
    proxy = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "swarmsplit.tools.netlab.netproxy",
            "--listen",
            f"127.0.0.1:{front}",
            "--to",
            f"127.0.0.1:{back}",
            *impair,
        ]
    )
    try:

        def up(port: int) -> bool:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
                return True
            except OSError:
                return False

        # the echo server too: a proxy that cannot reach it closes the client's connection (a reset, seen in CI)
        assert wait_until(lambda: up(back), timeout=20)
        assert wait_until(lambda: up(front), timeout=20)
        payload = random.Random(1).randbytes(300_000)
        got, rtt = _round_trip(front, payload)
        assert got == payload  # nothing lost, nothing reordered: loss on TCP is delay
        assert rtt >= 2 * 0.030  # two legs of at least 50 - 20 ms
    finally:
        kill_tree([proxy.pid, echo.pid])
        proxy.wait(timeout=10)
        echo.wait(timeout=10)


def test_a_loss_costs_one_retransmission_timeout_and_bad_settings_are_refused():
    rng = random.Random(0)
    holds = [Impairment(delay_ms=10, loss=0.5, rto_ms=200).hold_s(rng) for _ in range(2000)]
    assert {round(h, 3) for h in holds} == {0.01, 0.21}
    assert 0.45 < sum(h > 0.1 for h in holds) / len(holds) < 0.55
    for bad in ({"loss": 1.0}, {"delay_ms": -1}):
        with pytest.raises(ValueError):
            Impairment(**bad)
    r = subprocess.run(
        [sys.executable, "-m", "swarmsplit.tools.netlab.netproxy", "--listen", "x", "--to", "127.0.0.1:1"],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r.returncode == 2 and "expected HOST:PORT" in r.stderr
