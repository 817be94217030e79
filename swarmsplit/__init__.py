"""swarmsplit: flock splitting of E-puck robots by self-organized pairing, as working distributed software.

The one public face of the project (docs/api.md): every command as a function, the records and tables they
return, and the error every bad input raises.

    import swarmsplit
    result = swarmsplit.run(preset="calibrated", transport="inproc", seed=3)

The project's folders are installed under this name (`swarmsplit.agents`, `swarmsplit.world`, ...: pyproject.toml's
package-dir). Names are loaded on first use, so that a robot process, which imports `swarmsplit.agents`, never
loads the world, numpy or pandas that the API needs.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__all__ = [
    "Ablation",
    "ConfigError",
    "Explanation",
    "Reproduction",
    "Results",
    "Run",
    "RunPlan",
    "RunSummary",
    "Study",
    "StudyExplanation",
    "Sweep",
    "ablate",
    "bench",
    "bench_recording",
    "bench_scale",
    "bench_soak",
    "bench_study",
    "bench_viewer",
    "check_run",
    "explain",
    "figures",
    "load",
    "optimize",
    "plan_run",
    "reproduce",
    "results",
    "run",
    "scenario_of",
    "screenshot",
    "sweep",
    "table",
    "view",
]
# the module that defines each public name: the API's (swarmsplit/tools/api.py) but two
_WHERE = dict.fromkeys(__all__, "swarmsplit.tools.api") | {
    "RunSummary": "swarmsplit.world.summary",
    "ConfigError": "swarmsplit.runtime.typed_toml",
}


def __getattr__(name: str) -> Any:
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'swarmsplit' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # the next access is a plain lookup
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *__all__])


if TYPE_CHECKING:  # what a type checker and an editor see
    from swarmsplit.runtime.typed_toml import ConfigError
    from swarmsplit.tools.api import (
        Ablation,
        Explanation,
        Reproduction,
        Results,
        Run,
        RunPlan,
        Study,
        StudyExplanation,
        Sweep,
        ablate,
        bench,
        bench_recording,
        bench_scale,
        bench_soak,
        bench_study,
        bench_viewer,
        check_run,
        explain,
        figures,
        load,
        optimize,
        plan_run,
        reproduce,
        results,
        run,
        scenario_of,
        screenshot,
        sweep,
        table,
        view,
    )
    from swarmsplit.world.summary import RunSummary
