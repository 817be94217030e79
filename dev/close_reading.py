"""How each board reads a close neighbour: the range estimate of a robot at a true gap (centre distance minus two
body radii), as the log-domain median of `--window` packets and as their `--quantile` (what
`perception.range_window_ticks` and `perception.range_quantile` do, each packet's noise drawn afresh).

For each scenario's board, `DRAWS` windows at each gap, drawn by the world's own board model (dev/soft_edge.py's
`estimates`), and the estimate's gap: its median over the draws and its 10-90 % band. Prints a markdown table
(docs/method.md, "Perception on the real board"; studies/ablate/robust_range_quantile/README.md).

    python -m dev.close_reading --window 24 --quantile 0.7
"""

from __future__ import annotations

import argparse

import numpy as np

from dev.soft_edge import estimates
from swarmsplit.world.draws import Draws
from swarmsplit.world.scenario import load_scenario

DRAWS = 4_000
GAPS_CM = (1.0, 2.0, 3.0, 5.0, 7.5, 10.0, 15.0, 30.0)


def window_gaps(scenario: str, gap_cm: float, window: int, quantile: float, seed: int = 0) -> np.ndarray:
    """Per draw, the estimated gap (cm) of a robot at `gap_cm`: its window's log-median and its log-quantile."""
    offset = 2.0 * load_scenario(scenario).platform.body_radius_m
    draws = Draws(np.random.SeedSequence([seed, int(gap_cm * 100)]))
    one = estimates(scenario, offset + gap_cm / 100.0, DRAWS * window, draws).reshape(DRAWS, window)
    logs = np.log(np.maximum(one, 1e-6))
    est = np.exp(np.stack([np.median(logs, axis=1), np.quantile(logs, quantile, axis=1)]))
    return 100.0 * (est - offset)


def _cell(gaps: np.ndarray) -> str:
    lo, mid, hi = np.quantile(gaps, [0.1, 0.5, 0.9])
    return f"{mid:.1f} [{lo:.1f}, {hi:.1f}]"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--window", type=int, default=24, help="packets in the window (default: 24, robust's)")
    p.add_argument("--quantile", type=float, default=0.7, help="the quantile beside the median (default: 0.7)")
    args = p.parse_args(argv)
    if not 1 <= args.window <= 100 or not 0.05 <= args.quantile <= 0.95:
        p.error("--window takes 1 to 100 packets, --quantile 0.05 to 0.95")
    q = f"{args.quantile:g}-quantile"
    print(
        f"| true gap (cm) | paper: median of {args.window} | paper: {q} | real board: median of {args.window} "
        f"| real board: {q} |"
    )
    print("|---|---|---|---|---|")
    for g in GAPS_CM:
        cells = [_cell(row) for sc in ("paper", "real_board") for row in window_gaps(sc, g, args.window, args.quantile)]
        print(f"| {g:g} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
