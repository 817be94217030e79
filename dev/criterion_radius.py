"""What the criterion's radius changes: each run judged with its groups at the controller's R (docs/method.md,
"Three ranges") and again at the board's reach (as before R had its own field), the same run otherwise (the
radius only judges: the robots' runs are the same bits). Prints, per preset, how many runs split by each and how
many the change moves either way (docs/results.md, "What the criterion changes").

    python -m dev.criterion_radius --scenario real_board --seeds 100 --seed-start 500 --preset calibrated robust
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from swarmsplit.tools.experiment.launch import RunRequest, run
from swarmsplit.world.scenario import load_scenario


def verdicts(preset: str, scenario: str, seed: int, tmp: Path) -> tuple[bool, bool]:
    """The run's split with its groups at R, and at the board's reach."""
    sc = load_scenario(scenario, {"run.seed": seed})
    out = []
    for radius in (None, sc.platform.board_range_m):
        req = RunRequest(
            sc,
            preset,
            tmp / f"{preset}-{seed}-{radius}",
            record=False,
            transport="inproc",
            progress=False,
            keep_trajectory=False,
            group_radius_m=radius,
        )
        out.append(bool(run(req).summary.split))
    return out[0], out[1]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", default="real_board")
    p.add_argument("--preset", nargs="+", default=["calibrated"])
    p.add_argument("--seeds", type=int, default=100)
    p.add_argument("--seed-start", type=int, default=500)
    args = p.parse_args(argv)
    if args.seeds < 1 or args.seed_start < 0:
        p.error("--seeds takes 1 or more, --seed-start 0 or more")
    print("| preset | runs | split, groups at R | split, groups at the board's reach | moved in | moved out |")
    print("|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for preset in args.preset:
            pairs = [
                verdicts(preset, args.scenario, s, Path(tmp))
                for s in range(args.seed_start, args.seed_start + args.seeds)
            ]
            at_r, at_reach = sum(a for a, _ in pairs), sum(b for _, b in pairs)
            moved_in, moved_out = sum(a and not b for a, b in pairs), sum(b and not a for a, b in pairs)
            print(f"| `{preset}` | {len(pairs)} | {at_r} | {at_reach} | {moved_in} | {moved_out} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
