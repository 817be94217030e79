"""Progress of long work, shaped for where it goes: a bar on a terminal, a line every few seconds elsewhere.

A bar redraws itself with carriage returns, which a terminal shows as one line and a log file or a cluster
job's output keeps as one endless line (an 8-minute run once left a 146 KB line). So on a terminal this is
tqdm's bar; on anything else (a file, a pipe) it writes a plain line at most every `every_s` seconds, and one
at the end, each saying how far it is, how fast, and the last note.
"""

from __future__ import annotations

import sys
import time
from typing import Any, TextIO

LINE_EVERY_S = 10.0


class Lines:
    """tqdm's update / set_postfix_str / close, written as a line every `every_s` seconds."""

    def __init__(self, *, total: int, desc: str, unit: str, initial: int = 0, stream: TextIO, every_s: float) -> None:
        self.total, self.desc, self.unit, self.n = total, desc, unit, initial
        self.stream, self.every_s = stream, every_s
        self._start = self._last = time.monotonic()
        self._initial = initial
        self._note = ""

    def update(self, n: int = 1) -> None:
        self.n += n
        now = time.monotonic()
        if now - self._last >= self.every_s:
            self._write(now)

    def set_postfix_str(self, note: str, refresh: bool = True) -> None:
        self._note = note

    def _write(self, now: float) -> None:
        self._last = now
        rate = (self.n - self._initial) / max(now - self._start, 1e-9)
        left = (self.total - self.n) / rate if rate > 0 else float("nan")
        eta = f", {left:.0f} s left" if left == left else ""
        note = f"; {self._note}" if self._note else ""
        self.stream.write(f"{self.desc}: {self.n}/{self.total} {self.unit}s, {speed(rate, self.unit)}{eta}{note}\n")
        self.stream.flush()

    def close(self) -> None:
        self._write(time.monotonic())

    def __enter__(self) -> Lines:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def speed(rate: float, unit: str) -> str:
    """How fast, as tqdm says it: units a second, or seconds a unit when that is below one (a search's trials take
    minutes each, and "0.0/s" says nothing)."""
    if rate <= 0 or rate >= 1:
        return f"{rate:.1f}/s"
    return f"{1 / rate:.1f} s/{unit}"


class Nothing:
    """No progress at all (--quiet)."""

    def update(self, n: int = 1) -> None:
        pass

    def set_postfix_str(self, note: str, refresh: bool = True) -> None:
        pass

    def close(self) -> None:
        pass

    def __enter__(self) -> Nothing:
        return self

    def __exit__(self, *exc: object) -> None:
        pass


def progress(
    *,
    total: int,
    desc: str,
    unit: str,
    enabled: bool = True,
    initial: int = 0,
    stream: TextIO | None = None,
    every_s: float = LINE_EVERY_S,
    bar_format: str | None = None,
) -> Any:
    """A progress display for `total` units of work on stderr: a tqdm bar on a terminal, lines elsewhere."""
    stream = stream or sys.stderr
    if not enabled:
        return Nothing()
    if not stream.isatty():
        return Lines(total=total, desc=desc, unit=unit, initial=initial, stream=stream, every_s=every_s)
    from tqdm import tqdm

    kw = {"bar_format": bar_format} if bar_format else {}
    return tqdm(
        total=total, initial=initial, unit=unit, desc=desc, file=stream, dynamic_ncols=True, mininterval=0.5, **kw
    )
