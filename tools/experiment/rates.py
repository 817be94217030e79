"""The split rates measured for the named presets, so that a run that did not split can say how often its
preset splits (`swarmsplit run`): a failed method, not broken software. The table is rates.json beside this
file, written by `swarmsplit results --write` from the committed headline studies
(docs/results.md shows the same table)."""

from __future__ import annotations

import functools
import json
from importlib import resources
from typing import Any


@functools.cache
def table() -> dict[str, Any]:
    try:
        return json.loads(resources.files("swarmsplit.tools.experiment").joinpath("rates.json").read_text())
    except (OSError, ValueError):
        return {}


def rate_of(preset: str, scenario: str, condition: str = "default") -> dict[str, Any] | None:
    """{"splits", "runs", "wilson95", "seeds", "commit"} of a preset on a scenario (the 'default' condition:
    the scenario as it is), or None when it was not measured."""
    return table().get("rates", {}).get(scenario, {}).get(condition, {}).get(preset)
