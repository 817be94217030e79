"""How a preset's split depends on how much further one stimulated robot must turn than the other.

At t_on each stimulated robot turns from the flock's heading towards its stimulus vector (eq. 19-20). With
intensities from the robots' own odometry (eq. 7, `pairing.intensity_source = "broadcast"`) the robot that
must turn further looks the more excited, and eq. 8 sends its neighbours to it. This reads the committed
headline studies (studies/results/<study>/results.csv: each run's flock heading at t_on and whom each
stimulated robot leads at t_off) and prints, by the gap between the two turns, how many runs split and how
many left one stimulated robot alone, and which of the two that was (docs/results.md, "Why the paper's
method fails").
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Iterable
from pathlib import Path

from swarmsplit.runtime.typed_toml import ConfigError
from swarmsplit.tools.studies.sweep import read_rows
from swarmsplit.world.metrics import OUTCOMES, min_separation_deg, outcome_named_now
from swarmsplit.world.scenario import load_scenario

BINS = (
    (0.0, 30.0),
    (30.0, 60.0),
    (60.0, 89.9),
    (89.9, 180.1),
)  # degrees; exactly 90 when both vectors lie on one side of the heading
LONE = dict(OUTCOMES)["groups_of_at_least_two"]  # the outcome world/metrics.py names a lone stimulated robot


def turn_deg(heading_deg: float, vector: tuple[float, float]) -> float:
    """How far a robot heading `heading_deg` turns to face `vector` (eq. 19-20's a^e), in degrees."""
    return min_separation_deg([heading_deg, math.degrees(math.atan2(vector[1], vector[0]))])


def tally(runs: Iterable[dict[str, str]], vectors: list[tuple[float, float]]) -> tuple[dict, int, int]:
    """Per bin of the turn gap: [runs, split, a lone stimulated robot]; and of the lone-robot runs, how many, and
    in how many the lone one is the robot that turns less (runs: rows of a sweep's results.csv)."""
    counts = {b: [0, 0, 0] for b in BINS}
    lone = lone_turning_less = 0
    for r in runs:
        turns = [turn_deg(float(r["flock_heading_at_t_on_deg"]), v) for v in vectors]
        gap = abs(turns[0] - turns[1])
        row = counts[next(b for b in BINS if b[0] <= gap < b[1])]
        row[0] += 1
        row[1] += r["split"] == "True"
        if outcome_named_now(r["outcome"]) == LONE:  # a results.csv of any version
            row[2] += 1
            lone += 1
            led = [int(x) for x in r["recruits_at_t_off"].split("-")]  # in the order of the vectors
            lone_turning_less += led[turns.index(min(turns))] == 1
    return counts, lone, lone_turning_less


def table(counts: dict, lone: int, lone_turning_less: int) -> str:
    """The markdown table docs/results.md quotes, and the line on which robot is left alone."""
    lines = [
        "| one turn longer than the other by (degrees) | runs | split | a lone stimulated robot |",
        "|---|---|---|---|",
    ]
    for (lo, hi), (n, s, alone) in counts.items():
        label = "90 (both vectors on one side of the flock's heading)" if lo > 89 else f"{lo:.0f}-{hi:.0f}"
        lines.append(f"| {label} | {n} | {s} ({100 * s / n:.0f} %) | {alone} |" if n else f"| {label} | 0 | | |")
    lines.append(f"the lone robot is the one that turns less in {lone_turning_less} of {lone} runs")
    return "\n".join(lines)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--preset", default="calibrated")
    p.add_argument("--scenario", default="paper")
    p.add_argument("--studies", nargs="+", default=["calibrated-t30", "calibrated-t40", "calibrated-t50"])
    p.add_argument("--root", type=Path, default=Path("studies/results"))
    args = p.parse_args()
    try:
        vectors = load_scenario(args.scenario, {}).stimulus.vectors
    except ConfigError as exc:
        p.error(f"--scenario {args.scenario}: {exc}")  # one line, exit 2
    if len(vectors) != 2:
        p.error(f"--scenario {args.scenario}: {len(vectors)} stimulus vectors, this compares two")
    runs = []
    for study in args.studies:
        path = args.root / study / "results.csv"
        if not path.exists():
            p.error(f"--studies {study}: no {path}")
        runs += [r for r in read_rows(path) if r["preset"] == args.preset and r["scenario"] == args.scenario]
    if not runs:
        p.error(f"no runs of --preset {args.preset} on --scenario {args.scenario} in {args.studies}")
    print(f"{args.preset} on {args.scenario}, {', '.join(args.studies)}")
    print(table(*tally(runs, vectors)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
