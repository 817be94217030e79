"""swarmsplit: flock splitting of E-puck robots by self-organized pairing, as working distributed software.

The Python API (docs/api.md) lives in tools/api.py; this module hands it on, so that a notebook can say

    import swarmsplit
    result = swarmsplit.run(preset="calibrated", transport="inproc", seed=3)
"""

from tools.api import (
    Ablation,
    Reproduction,
    Results,
    Run,
    RunPlan,
    Study,
    Sweep,
    ablate,
    bench,
    bench_recording,
    bench_soak,
    bench_study,
    bench_viewer,
    check_run,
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
from world.summary import RunSummary

__all__ = [
    "Ablation",
    "Reproduction",
    "Results",
    "Run",
    "RunPlan",
    "RunSummary",
    "Study",
    "Sweep",
    "ablate",
    "bench",
    "bench_recording",
    "bench_soak",
    "bench_study",
    "bench_viewer",
    "check_run",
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
