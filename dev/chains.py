"""Where each robot's chain of leaders ends at one moment of a run: at a stimulated robot, in a loop that reaches
none, or at a robot that follows no one (studies/ablate/robust_relay/README.md). Each seed is run in this process
with the robots' own controllers, as `swarmsplit explain` runs it (tools/review/explain.py); prints a markdown table,
a line a seed.

    python -m dev.chains --preset robust --scenario real_board --seeds 460 469
"""

from __future__ import annotations

import argparse
from collections import Counter

from dev.viewed import views_of_run
from swarmsplit.tools.review.explain import CHAIN_ENDS as ENDS
from swarmsplit.tools.review.explain import chain_ends


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m dev.chains", description=__doc__.split("\n\n")[0])
    ap.add_argument("--preset", default="robust", help="a preset's name or TOML file")
    ap.add_argument("--scenario", default=None, help="paper (default) or real_board")
    ap.add_argument("--seeds", nargs=2, type=int, required=True, metavar=("FIRST", "LAST"), help="seeds, inclusive")
    ap.add_argument("--at", type=float, default=None, help="the moment, s (default: the scenario's t_off)")
    args = ap.parse_args(argv)
    first, last = args.seeds
    if last < first or first < 0:
        ap.error(f"--seeds {first} {last}: expected 0 <= FIRST <= LAST")
    from swarmsplit.agents.config import ConfigError

    total: Counter[str] = Counter()
    print(f"| seed | {' | '.join(ENDS)} |\n|---|---|---|---|")
    for seed in range(first, last + 1):
        try:
            world = views_of_run(args.preset, args.scenario, seed).world
        except ConfigError as e:
            ap.error(str(e))
        at = world.scenario.stimulus.t_off if args.at is None else args.at
        k = int(round(at / world.dt)) - 1
        if not 0 <= k < len(world.history_partner):
            ap.error(f"--at {at}: outside the run's 0-{world.scenario.run.duration_s:g} s")
        got = chain_ends([int(p) for p in world.history_partner[k]], {int(s) for s in world.stimulated})
        total += got
        print(f"| {seed} | " + " | ".join(str(got[e]) for e in ENDS) + " |")
    print("| all | " + " | ".join(str(total[e]) for e in ENDS) + " |")


if __name__ == "__main__":
    main()
