"""A small study through the Python API: the split rate of a preset as the channel loses packets, with the
plain flocking controller beside it as the control, plotted with its 95 % Wilson intervals.

    python docs/examples/loss_study.py --out studies/example --seeds 20

(tests/integration/test_api.py runs it with 2 seeds and a short run.) A sweep is resumable: run it again and
only the runs that are missing are made.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

import swarmsplit


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("studies/example"))
    p.add_argument("--seeds", type=int, default=20)
    p.add_argument("--preset", default="robust")
    p.add_argument("--duration", type=float, default=None, help="seconds a run (default: the scenario's, 120)")
    args = p.parse_args()

    fix = {"run.duration_s": args.duration} if args.duration else {}
    losses = [0.0, 0.2, 0.4]
    fig, ax = plt.subplots(figsize=(5, 3.5))
    for controller in ("pairing", "flocking"):
        study = swarmsplit.sweep(
            out=args.out / controller,
            grid={"channel.loss": losses},
            seeds=args.seeds,
            preset=args.preset,
            controller=controller,
            fix=fix,
        )
        rates = study.rates.sort_values("channel.loss")
        print(f"{controller}:\n{rates[['channel.loss', 'splits', 'runs', 'split_rate']].to_string(index=False)}")
        low = rates["split_rate"] - rates["ci95_low"]
        high = rates["ci95_high"] - rates["split_rate"]
        ax.errorbar(
            rates["channel.loss"],
            rates["split_rate"],
            yerr=[low, high],
            marker="o",
            capsize=3,
            label=f"{args.preset}, {controller}",
        )
    ax.set_xlabel("packet loss")
    ax.set_ylabel("split rate (95 % Wilson)")
    ax.set_ylim(-0.05, 1.05)
    ax.legend()
    fig.tight_layout()
    fig.savefig(args.out / "split_rate_by_loss.png", dpi=120)
    print(f"figure: {args.out / 'split_rate_by_loss.png'}")


if __name__ == "__main__":
    main()
