"""Is the heading loop stable with d ticks of delay? The linearised loop of one robot turning towards a
direction it perceives d ticks late, through the control filter (docs/robustness.md, "Delay and the gains").

A robot's heading error x (the angle from its heading to the direction it steers to, eq. 16) shrinks each tick
by its turn w dt = k_w dt a, where a is the filtered angle of the control vector: a_k = l e_k + (1 - l) a_{k-1}
(motion.control_filter = l, `lam` below; the filter's previous vector turned into the robot's current frame, eq. 9 and
docs/method.md), and e_k = x_{k-d} the error it perceives, d ticks old:

    x_{k+1} = x_k - g a_k,   a_k = l x_{k-d} + (1 - l) a_{k-1},   g = k_w dt

Its characteristic polynomial, in z:  (z - 1)(z - (1 - l)) z^d + g l = 0  (times z for the shift of x). The loop
is stable when every root lies inside the unit circle; the largest modulus says how fast an error dies out
(its ticks to fall by e: -1 / ln|z|).

    python dev/delay_stability.py --k-w 5 --filter 0.3 --dt 0.064 --delays 0-6
"""

from __future__ import annotations

import argparse
import math

import numpy as np


def spectral_radius(g: float, lam: float, d: int) -> float:
    """The largest root modulus of (z - 1)(z - (1 - lam)) z^d + g lam."""
    poly = np.polymul(np.polymul([1.0, -1.0], [1.0, -(1.0 - lam)]), [1.0] + [0.0] * d)
    poly[-1] += g * lam
    return float(max(abs(np.roots(poly))))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--k-w", type=float, default=5.0)
    p.add_argument("--filter", type=float, default=0.3, help="motion.control_filter")
    p.add_argument("--dt", type=float, default=0.064)
    p.add_argument("--delays", default="0-6", help="ticks, e.g. 0-6")
    args = p.parse_args()
    lo, _, hi = args.delays.partition("-")
    g = args.k_w * args.dt
    print(f"g = k_w dt = {g:.3f}, control filter {args.filter:g}")
    print("| delay (ticks) | largest root modulus | stable | ticks for an error to fall by e |")
    print("|---|---|---|---|")
    for d in range(int(lo), int(hi or lo) + 1):
        rho = spectral_radius(g, args.filter, d)
        settle = "-" if rho >= 1.0 else f"{-1.0 / math.log(rho):.1f}"
        print(f"| {d} | {rho:.3f} | {'yes' if rho < 1.0 else 'no'} | {settle} |")


if __name__ == "__main__":
    main()
