"""swarmsplit: flock splitting of E-puck robots by self-organized pairing, as working distributed software.

The Python API (docs/api.md) lives in tools/api.py; this module hands it on, so that a notebook can say

    import swarmsplit
    result = swarmsplit.run(preset="calibrated", transport="inproc", seed=3)
"""

from tools.api import (
    Ablation,
    Reproduction,
    Run,
    Study,
    Sweep,
    ablate,
    bench,
    bench_study,
    check_run,
    figures,
    load,
    optimize,
    reproduce,
    run,
    scenario_of,
    sweep,
    table,
)
from world.summary import RunSummary

__all__ = [
    "Ablation",
    "Reproduction",
    "Run",
    "RunSummary",
    "Study",
    "Sweep",
    "ablate",
    "bench",
    "bench_study",
    "check_run",
    "figures",
    "load",
    "optimize",
    "reproduce",
    "run",
    "scenario_of",
    "sweep",
    "table",
]
