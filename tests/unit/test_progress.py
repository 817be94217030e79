"""The progress lines written where stderr is not a terminal (runtime/progress.py)."""

from __future__ import annotations

import io

import pytest

from swarmsplit.runtime.progress import Lines, progress, speed


@pytest.mark.parametrize(
    ("rate", "expected"),
    [(0.0, "0.0/s"), (2.5, "2.5/s"), (1.0, "1.0/s"), (0.5, "2.0 s/trial"), (1 / 120, "120.0 s/trial")],
)
def test_speed_says_seconds_a_unit_below_one_a_second(rate: float, expected: str) -> None:
    assert speed(rate, "trial") == expected


def test_lines_on_a_pipe_say_how_far_how_fast_and_the_note() -> None:
    out = io.StringIO()
    bar = progress(total=4, desc="optimize", unit="trial", initial=1, stream=out, every_s=3600.0)
    assert isinstance(bar, Lines)
    bar.update()  # within every_s: nothing written yet
    assert out.getvalue() == ""
    bar.set_postfix_str("best 0.48")
    bar.close()
    line = out.getvalue()
    assert line.count("\n") == 1 and "\r" not in line
    assert line.startswith("optimize: 2/4 trials, ")
    assert line.rstrip().endswith("s left; best 0.48")


def test_quiet_writes_nothing() -> None:
    out = io.StringIO()
    with progress(total=3, desc="sweep", unit="run", enabled=False, stream=out) as bar:
        bar.update(3)
    assert out.getvalue() == ""
