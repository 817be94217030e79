"""How soft the neighbourhood's edge is: the chance that a robot at a true centre distance d is a neighbour,
N_i = {j : d_ij <= R} with d_ij the robot's own estimate (docs/method.md, "Three ranges").

For each scenario's board, `DRAWS` packets at each true distance, their range estimates drawn by the world's own
board model (world/rab.py for Table 1's robot; world/real_board.py's measured power law for the real E-puck), and
the share within R: of one packet's estimate, and of the log-domain median of `--window` packets (what
`perception.range_window_ticks` does, each packet's noise drawn afresh). Prints a markdown table
(docs/robustness.md, "The neighbourhood on the real board").

    python -m dev.soft_edge --radius 0.4 --window 5
"""

from __future__ import annotations

import argparse

import numpy as np

from swarmsplit.world.draws import Draws
from swarmsplit.world.rab import RabModel, measure
from swarmsplit.world.real_board import load_range_table
from swarmsplit.world.scenario import load_scenario

DRAWS = 20_000
DISTANCES = (0.2, 0.3, 0.35, 0.4, 0.45, 0.5, 0.6, 0.8)


def estimates(scenario: str, distance_m: float, n: int, draws: Draws) -> np.ndarray:
    """n range estimates of a robot `distance_m` away (centre to centre), as the scenario's board gives them."""
    sc = load_scenario(scenario)
    if sc.rab.range_model == "real_epuck":
        table = load_range_table(sc.rab.range_table, offset_m=2.0 * sc.platform.body_radius_m)
        return table.draw(np.full(n, distance_m), draws)
    heading = draws.uniforms_in(-np.pi, np.pi, n)  # the receiver's heading, uniform: every bearing of the sender
    pose = np.column_stack([np.zeros(n), np.zeros(n), heading])
    ranges, _ = measure(
        RabModel(sc.rab, sc.platform.body_radius_m), pose, np.column_stack([np.full(n, distance_m), np.zeros(n)]), draws
    )
    return ranges


def share_within(scenario: str, distance_m: float, radius_m: float, window: int, seed: int = 0) -> tuple[float, float]:
    """The share of one packet's estimates within R, and of the log-medians of `window` packets."""
    draws = Draws(np.random.SeedSequence([seed, int(distance_m * 1e4)]))
    one = estimates(scenario, distance_m, DRAWS * window, draws).reshape(DRAWS, window)
    med = np.exp(np.median(np.log(np.maximum(one, 1e-6)), axis=1))
    return float(np.mean(one[:, 0] <= radius_m)), float(np.mean(med <= radius_m))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--radius", type=float, default=0.4, help="R, m (default: 0.4, Table 1's)")
    p.add_argument("--window", type=int, default=5, help="packets of the log-domain median (default: 5)")
    args = p.parse_args(argv)
    if not 0.0 < args.radius <= 100.0 or not 1 <= args.window <= 100:
        p.error("--radius takes a distance in (0, 100] m, --window 1 to 100 packets")
    print(
        f"| true centre distance (m) | paper: one packet | paper: median of {args.window} | real board: one packet "
        f"| real board: median of {args.window} |"
    )
    print("|---|---|---|---|---|")
    for d in DISTANCES:
        cells = [share_within(sc, d, args.radius, args.window) for sc in ("paper", "real_board")]
        print(f"| {d:.2f} | " + " | ".join(f"{v:.0%}" for pair in cells for v in pair) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
