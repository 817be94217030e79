"""Shared helpers: real processes on loopback, always cleaned up by process group; the test layers.

Layers, by directory, each a marker: `unit` (one process), `integration` (real processes on loopback),
`system` (network namespaces, the browser). `pytest -m "not system"` is the quick loop. A system test that
cannot run here skips with the reason, unless SWARMSPLIT_REQUIRE_SYSTEM=1 (set by CI): then it fails, so that
a green CI means it ran.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

LAYERS = ("unit", "integration", "system")


def pytest_sessionstart(session: pytest.Session) -> None:
    """Fill numba's cache once, before any test starts a process: on a fresh checkout every process that runs a
    tick would otherwise compile the same kernels side by side (about 20 s of CPU each on 2 cores)."""
    if hasattr(session.config, "workerinput"):
        return  # a pytest-xdist worker: the controller filled the cache before it started the workers
    import tempfile

    from swarmsplit.tools.experiment.launch import RunRequest, run
    from swarmsplit.world.scenario import load_scenario
    from swarmsplit.world.sim import warm_up

    warm_up()  # the world's kernels and the Rx encoder of a distributed run
    with tempfile.TemporaryDirectory() as tmp:
        for scenario in (None, "real_board"):  # the batched controllers, the real board's kernels
            scen = load_scenario(scenario, {"run.duration_s": 1.0})
            run(
                RunRequest(
                    scenario=scen,
                    preset="robust",
                    out=Path(tmp) / str(scenario),
                    transport="inproc",
                    progress=False,
                    record=False,
                )
            )


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        layer = Path(str(item.fspath)).parent.name
        if layer in LAYERS:
            item.add_marker(getattr(pytest.mark, layer))


def require(condition: bool, reason: str) -> None:
    """Skip a system test that cannot run here, or fail it where it must run (SWARMSPLIT_REQUIRE_SYSTEM=1)."""
    if condition:
        return
    if os.environ.get("SWARMSPLIT_REQUIRE_SYSTEM") == "1":
        pytest.fail(f"cannot run here, and SWARMSPLIT_REQUIRE_SYSTEM=1: {reason}")
    pytest.skip(reason)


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


def descendants(pid: int) -> list[int]:
    """Every living process started by `pid`, directly or not (from /proc's parent links)."""
    parent_of: dict[int, int] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                parent_of[int(entry.name)] = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                continue
    out, frontier = [], [pid]
    while frontier:
        kids = [p for p, pp in parent_of.items() if pp in frontier]
        out += kids
        frontier = kids
    return out


def kill_tree(pids: list[int]) -> None:
    """SIGKILL each pid's process group and every process it started (agents lead groups of their own)."""
    victims = list(pids)
    for pid in pids:
        victims += descendants(pid)
    for pid in victims:
        for kill in (os.killpg, os.kill):
            try:
                kill(pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass


class Cli:
    """Runs `swarmsplit ...` as a real process; remembers every pid it must clean up."""

    def __init__(self) -> None:
        self.procs: list[subprocess.Popen] = []
        self.extra_pids: list[int] = []

    def start(self, *args: str, **kw) -> subprocess.Popen:
        p = subprocess.Popen(
            [sys.executable, "-m", "swarmsplit.tools.cli", *args],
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
            kill_tree([p.pid])
            out, err = p.communicate()
            raise AssertionError(f"swarmsplit {args} did not finish in {timeout} s:\n{err.decode()[-3000:]}") from None
        return subprocess.CompletedProcess(p.args, p.returncode, out.decode(), err.decode())

    def track_agents(self, summary_path: Path) -> list[int]:
        """Pids of the agents a run reported, so that teardown can check and kill them."""
        pids = [a["pid"] for a in json.loads(summary_path.read_text())["agents"]]
        self.extra_pids.extend(pids)
        return pids

    def cleanup(self) -> None:
        kill_tree([p.pid for p in self.procs if p.poll() is None] + self.extra_pids)
        for p in self.procs:
            if p.poll() is None:
                p.wait(timeout=10)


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
