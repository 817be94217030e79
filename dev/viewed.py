"""One run of a preset on a scenario with every robot's View of every tick, as `swarmsplit explain` makes it
(tools/review/explain.py; the same bits as the robot processes), for the tools of dev/ that take runs apart."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

import swarmsplit
from swarmsplit.tools.review.explain import ViewedRun, run_with_views


def views_of_run(preset: str, scenario: str | None = None, seed: int = 0, **run: Any) -> ViewedRun:
    """The run (its outputs in a directory removed after); `run`: more of `swarmsplit.run`'s keywords."""
    with tempfile.TemporaryDirectory() as tmp:
        plan = swarmsplit.plan_run(
            preset=preset, scenario=scenario, seed=seed, transport="inproc", record=False, out=Path(tmp) / "run", **run
        )
        return run_with_views(plan)
