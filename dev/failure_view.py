"""Why a run did not split, from the robots' own view: who each robot follows around the stimulus, and the
intensity c_j each robot perceives of the stimulated robots against its threshold c* (eq. 7-8).

The run is made in this process with each robot's own controller (`agents.process.Agent`, the same bits as
the robot processes) and every robot's `View` of every tick (bus_schema: what it heard, its leader, its c),
the record the rerun recording's "robots' view" holds. The figure has three panels over [t_on - 5 s, t_off]:
the leader each robot follows; for each stimulated robot, the c_j every other robot perceives of it, with c*
dashed; and the number of robots each stimulated robot leads (the chains of `world/metrics.py: recruits`).

    python dev/failure_view.py --preset calibrated --scenario real_board --seed 501 --out docs/figures/failure_view.png
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from swarmsplit.agents.interface import controller_factory
from swarmsplit.agents.process import Agent
from swarmsplit.tools.experiment.launch import InprocLink
from swarmsplit.world.loop import clock_for, run
from swarmsplit.world.metrics import recruits
from swarmsplit.world.scenario import load_scenario
from swarmsplit.world.sim import World


def views_of_run(preset: str, scenario: str | None, seed: int) -> tuple[World, list[dict[int, Any]], float]:
    """The run, every robot's View per tick ({tick: {robot: View}} as a list) and the preset's c*."""
    scen = load_scenario(scenario, {"run.seed": seed})
    make = controller_factory("pairing", preset)
    world = World(scen)
    world.view_robots = frozenset(range(world.n))
    link = InprocLink({i: Agent(i, make(i)) for i in range(world.n)}, wire=False)
    per_tick: list[dict[int, Any]] = []

    def take(_w: World) -> None:
        got: dict[int, Any] = {}
        while link.views:
            v = link.views.popleft()
            got[v.robot_id] = v
        per_tick.append(got)

    run(world, link, clock_for("lockstep", dt=world.dt, reply_timeout_s=1.0), observers=[take])
    return world, per_tick, float(make.config.pairing.c_star)


def figure(preset: str, scenario: str | None, seed: int, out: Path) -> str:
    """Draw the three panels; return one line per stimulated robot: who it led, and when each follower left."""
    import warnings

    import matplotlib

    warnings.filterwarnings("ignore", "All-NaN slice")  # a tick where no one hears a stimulated robot: a gap

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    world, views, c_star = views_of_run(preset, scenario, seed)
    scen = world.scenario
    dt, n = world.dt, world.n
    stim = list(world.stimulated or [])  # chosen at t_on (docs/method.md, "Which robots sense the stimulus")
    k0 = max(0, int(round((scen.stimulus.t_on - 5.0) / dt)))
    k1 = min(len(views), int(round(scen.stimulus.t_off / dt)))
    ticks = np.arange(k0, k1)
    t = ticks * dt
    leader = np.array([[views[k][i].leader if i in views[k] else -1 for i in range(n)] for k in ticks])
    # panel 1: which stimulated robot's chain of leaders each robot is in (world/metrics.py: recruits)
    chain = np.array([[_chain_head(leader[row], i, stim) for i in range(n)] for row in range(len(ticks))])
    fig, axes = plt.subplots(3, 1, figsize=(10, 8.5), sharex=True)
    colours = np.full(chain.shape, 0.0)
    for idx, s in enumerate(stim):
        colours[chain == s] = idx + 1
    from matplotlib.colors import ListedColormap

    cmap = ListedColormap(["0.85", *[f"C{idx}" for idx in range(len(stim))]])  # panel 3's colours
    axes[0].imshow(
        colours.T,
        aspect="auto",
        interpolation="nearest",
        cmap=cmap,
        vmin=-0.5,
        vmax=len(stim) + 0.5,
        extent=(t[0], t[-1] + dt, n - 0.5, -0.5),
    )
    axes[0].set_yticks(range(n), [f"{i}*" if i in stim else str(i) for i in range(n)], fontsize=7)
    axes[0].set_ylabel("robot (* stimulated)")
    axes[0].set_title(
        "in whose chain of leaders each robot is: "
        + ", ".join(f"{name} robot {s}'s" for name, s in zip(("blue", "orange", "green"), stim, strict=False))
        + "; grey neither",
        fontsize=9,
    )
    # panel 2: how excited the stimulated robots look to the others, against the most excited other neighbour
    others = np.full((len(ticks), n), np.nan)
    lines = []
    for s in stim:
        c = np.full((len(ticks), n), np.nan)
        for row, k in enumerate(ticks):
            for i, v in views[k].items():
                rest = [nb[3] for nb in v.neighbours if int(nb[0]) not in stim and np.isfinite(nb[3])]
                if rest:
                    others[row, i] = max(rest)
                for nb in v.neighbours:
                    if int(nb[0]) == s and i != s:
                        c[row, i] = nb[3]
        axes[1].semilogy(
            t,
            np.clip(np.nanmedian(c, axis=1), 1e-3, None),
            lw=1.4,
            label=f"c_j of robot {s}, median over the robots that hear it",
        )
        led = [recruits(leader[row], stim)[stim.index(s)] for row in range(len(ticks))]
        axes[2].plot(t, led, label=f"led by robot {s}")
        after_on = int(round(scen.stimulus.t_on / dt)) - k0 + int(round(1.0 / dt))
        followers = [j for j in range(n) if j != s and 0 <= after_on < len(ticks) and leader[after_on, j] == s]
        left = []
        for j in followers:
            gone = np.flatnonzero(leader[after_on:, j] != s)
            if len(gone):
                row = after_on + int(gone[0])
                left.append(f"robot {j} left it at t = {t[row]:.2f} s for {leader[row, j]}")
        lines.append(
            f"robot {s}: followed 1 s after t_on by {followers or 'no one'}" + ("; " + "; ".join(left) if left else "")
        )
    axes[1].semilogy(
        t,
        np.clip(np.nanmedian(others, axis=1), 1e-3, None),
        lw=1.0,
        color="grey",
        label="the most excited unstimulated neighbour's c_j, median over robots",
    )
    axes[1].legend(fontsize=7, loc="lower left")
    axes[1].axhline(c_star, ls="--", color="k", lw=1)
    axes[1].set_ylabel("perceived intensity c_j (rad/s)")
    axes[2].set_ylabel("robots led")
    axes[2].set_xlabel("t (s)")
    axes[2].legend(fontsize=8)
    for ax in axes:
        ax.axvline(scen.stimulus.t_on, color="grey", lw=0.8)
    fig.suptitle(
        f"{preset} on {scenario or 'paper'}, seed {seed}: the robots' own view around the stimulus "
        f"(c* = {c_star:.2f} dashed)"
    )
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    return "\n".join(lines)


def _chain_head(partners: np.ndarray, j: int, stim: list[int]) -> int:
    """The stimulated robot that robot j's chain of leaders reaches first, or -1."""
    seen: set[int] = set()
    while j != -1 and j not in seen:
        if j in stim:
            return j
        seen.add(j)
        j = int(partners[j])
    return -1


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--preset", default="calibrated")
    p.add_argument("--scenario", default=None, help="paper (default) or real_board")
    p.add_argument("--seed", type=int, required=True)
    p.add_argument("--out", type=Path, default=Path("failure_view.png"))
    args = p.parse_args()
    print(figure(args.preset, args.scenario, args.seed, args.out))
    print(f"figure: {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
