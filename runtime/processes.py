"""Child processes of a run, and how they end: one owner of the exit codes and of stopping children.

Every process this project starts (robots, the web viewer, the network lab's hosts) leads its own process
group, so that stopping one by its pid's group also ends anything it started, and nothing is stopped by name.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from collections.abc import Iterable
from enum import IntEnum


class Exit(IntEnum):
    """The exit status of every swarmsplit command and robot process."""

    OK = 0  # completed
    FAILED = 1  # ran, and failed (the reason on stderr)
    USAGE = 2  # bad input: one line naming the option, field or file
    WORLD_GONE = 3  # a robot whose world went away
    IDLE = 4  # a robot that heard nothing for its idle timeout
    CONNECT = 5  # a robot that could not join the world's bus
    INTERRUPTED = 130  # Ctrl-C or SIGTERM (partial outputs kept)


def default_jobs() -> int:
    """Processes to run side by side by default: the cores this process may run on."""
    return max(1, len(os.sched_getaffinity(0)))


def stop(procs: Iterable[subprocess.Popen], *, grace_s: float = 0.0, term_s: float = 2.0, kill_s: float = 2.0) -> None:
    """End child processes: wait up to `grace_s` for them to exit by themselves, then SIGTERM and, after
    `term_s`, SIGKILL the process group of each that has not (by its pid), and reap them."""
    procs = list(procs)
    deadline = time.monotonic() + grace_s
    for p in procs:
        try:
            p.wait(timeout=max(deadline - time.monotonic(), 0.01))
        except subprocess.TimeoutExpired:
            pass
    for sig, wait_s in ((signal.SIGTERM, term_s), (signal.SIGKILL, kill_s)):
        alive = [p for p in procs if p.poll() is None]
        if not alive:
            return
        for p in alive:
            try:
                os.killpg(p.pid, sig)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + wait_s
        for p in alive:
            try:
                p.wait(timeout=max(0.05, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
