"""Shared helpers: real processes on loopback, always cleaned up by pid."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest


def pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    # a zombie (exited, not yet reaped by its parent) counts as gone
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] != "Z"
    except OSError:
        return False


def kill_pids(pids: list[int]) -> None:
    for pid in pids:
        if pid_alive(pid):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass


class Cli:
    """Runs `swarmsplit ...` as a real process; remembers every pid it must clean up."""

    def __init__(self) -> None:
        self.procs: list[subprocess.Popen] = []
        self.extra_pids: list[int] = []

    def start(self, *args: str, **kw) -> subprocess.Popen:
        p = subprocess.Popen(
            [sys.executable, "-m", "tools.cli", *args],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            start_new_session=True,
            **kw,
        )
        self.procs.append(p)
        return p

    def run(self, *args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
        p = self.start(*args)
        try:
            out, err = p.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            p.kill()
            out, err = p.communicate()
            raise AssertionError(f"swarmsplit {args} did not finish in {timeout} s:\n{err.decode()[-3000:]}") from None
        return subprocess.CompletedProcess(p.args, p.returncode, out.decode(), err.decode())

    def track_agents(self, summary_path: Path) -> list[int]:
        """Pids of the agents a run reported, so that teardown can check and kill them."""
        pids = [a["pid"] for a in json.loads(summary_path.read_text())["agents"]]
        self.extra_pids.extend(pids)
        return pids

    def cleanup(self) -> None:
        for p in self.procs:
            if p.poll() is None:
                p.kill()
                p.wait(timeout=10)
        kill_pids(self.extra_pids)


@pytest.fixture
def cli():
    c = Cli()
    yield c
    c.cleanup()


def wait_until(pred, timeout: float, step: float = 0.05) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(step)
    return pred()
