"""Why one run split or did not, from the robots' own view (`swarmsplit explain`): whom each robot follows, how
excited each stimulated robot looks to the others against c* (eq. 7-8), how many robots each leads, and how the
criterion's groups form and merge, from t_on - 5 s to the end of the run.

The run is made again in this process with each robot's own controller (`agents.process.Agent`, the same bits as
the robot processes) and every robot's `View` of every tick (bus_schema: what it heard, its leader, its c), the
record the rerun recording's robots' view holds. The summary is the run's own (tools/experiment/launch.py makes
it, as for every run), so the verdict is the one `swarmsplit run` prints for the same options.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from swarmsplit.bus_schema.messages import View
from swarmsplit.world.metrics import RECRUIT_AFTER_S, chain_end, groups_from_labels, recruits
from swarmsplit.world.sim import World
from swarmsplit.world.summary import RunSummary

CHAIN_ENDS = ("a stimulated robot", "a loop", "no leader")  # where a robot's chain of leaders ends


class Incomplete(Exception):
    """The run did not complete (interrupted, or it failed): its summary says how far it came and why."""

    def __init__(self, summary: RunSummary, exit_code: int) -> None:
        super().__init__(f"the run did not complete ({summary.reason})")
        self.summary, self.exit_code = summary, exit_code  # the launcher's: 130 interrupted, 1 failed


@dataclass
class ViewedRun:
    """A run made with every robot's View of every tick: its summary, its world (true state, every tick's
    partners and groups), `views[k][i]` robot i's View at tick k, and the pairing's threshold c* (None for a
    controller without one)."""

    summary: RunSummary
    world: World
    views: list[dict[int, View]]
    c_star: float | None
    out: Path

    @property
    def stimulated(self) -> list[int]:
        return [int(s) for s in (self.world.stimulated or [])]

    def tick_of(self, t: float) -> int:
        """The tick whose partners and Views were decided at time t (clipped to the run)."""
        return min(max(int(round(t / self.world.dt)), 0), self.world.tick - 1)


def run_with_views(plan: Any, **request: Any) -> ViewedRun:
    """Make the run of `plan` (tools/api.py: RunPlan, transport inproc) with every robot's View of every tick, each
    robot on its own controller (not the batched loop: the same bits); Incomplete if the run does not complete.
    `request`: more of the launcher's RunRequest fields (how the summary names the preset)."""
    per_tick: list[dict[int, View]] = []
    seen: list[World] = []

    def sink(world: World, views: list[Any]) -> None:
        if not seen:
            seen.append(world)
        per_tick.append({v.robot_id: v for v in views})

    run = plan.run(view_sink=sink, batched=False, **request)
    if not run.summary.completed or not seen:
        raise Incomplete(run.summary, run.exit_code)
    pairing = run.summary.controller_config.get("pairing") or {}
    c_star = pairing.get("c_star")
    return ViewedRun(run.summary, seen[0], per_tick, None if c_star is None else float(c_star), run.out)


def chain_end_of(partners: Any, stimulated: Any, i: int) -> str:
    """Where robot i's chain of leaders (`partners[j]`, -1 for none) ends: one of CHAIN_ENDS. A stimulated robot ends
    its own chain, as `world/metrics.py: recruits` counts it (the walk is its `chain_end`)."""
    j, looped = chain_end(partners, stimulated, i)
    return CHAIN_ENDS[0] if j in stimulated else CHAIN_ENDS[1] if looped else CHAIN_ENDS[2]


def chain_ends(partners: Any, stimulated: Any) -> Counter[str]:
    """How many robots' chains of leaders end each way (CHAIN_ENDS)."""
    stop = set(stimulated)
    return Counter(chain_end_of(partners, stop, i) for i in range(len(partners)))


def _groups_text(groups: list[list[int]], stimulated: list[int]) -> str:
    # "6 [0, 2, 3*, ...] + 4 [...]": each group's size and members, its stimulated robots starred
    parts = []
    for g in sorted(groups, key=len, reverse=True):
        members = ", ".join(f"{i}*" if i in stimulated else str(i) for i in g) if len(g) <= 20 else "..."
        parts.append(f"{len(g)} [{members}]")
    return " + ".join(parts)


def title(s: RunSummary, overrides: dict[str, Any] | None = None) -> str:
    """The run in a few words: its preset with the fields set on it (`overrides`, default the summary's: a run made
    again from its resolved preset has none of its own), scenario, seed and robots."""
    given = s.controller_overrides if overrides is None else overrides
    set_on = ", ".join(f"{k}={v}" for k, v in sorted(given.items()))
    return f"{s.preset}{f' ({set_on})' if set_on else ''} on {s.scenario or 'paper'}, seed {s.seed}, {s.robots} robots"


@dataclass(frozen=True)
class Story:
    """What a run's robots did around the stimulus (`story`): for each stimulated robot, the robots it leads 1 s
    after t_on (itself not counted), its direct followers then and when each left it (robot, time, the leader it
    left for or -1); where the chains of leaders end at t_off and whom each stimulated robot leads then; the groups
    at t_off and at the end; when the two stimulated robots' groups first parted after t_on, met again, and were
    last together (None where they did not)."""

    stimulated: list[int]
    t_on: float
    t_off: float
    led_after_t_on: list[int]
    direct: list[list[int]]
    left: list[list[tuple[int, float, int]]]
    ends_at_t_off: Counter[str]
    led_at_t_off: list[int]
    groups_at_t_off: list[list[int]]
    groups_at_end: list[list[int]]
    parted_s: float | None = None
    met_again_s: float | None = None
    last_together_s: float | None = None


def story(vr: ViewedRun) -> Story | None:
    """The run's Story; None when no robot sensed the stimulus (none chosen, or the run ended before t_on)."""
    w, s, stim = vr.world, vr.summary, vr.stimulated
    t_on, t_off = float(w.scenario.stimulus.t_on), float(w.scenario.stimulus.t_off)
    if not stim or t_on >= s.duration_s:
        return None
    partners = w.history_partner[: w.tick]  # the ticks run (an interrupted run has fewer)
    # the ticks the summary reads its recruits at (world/metrics.py): 1 s after t_on, and the stimulus's last
    k_on = vr.tick_of(t_on + RECRUIT_AFTER_S)
    k_off = vr.tick_of(t_off - w.dt)
    direct, left = [], []
    for st in stim:
        followers = [j for j in range(w.n) if j != st and partners[k_on, j] == st]
        gone = []
        for j in followers:
            after = np.flatnonzero(partners[k_on:, j] != st)
            if len(after):
                k = k_on + int(after[0])
                gone.append((j, k * w.dt, int(partners[k, j])))
        direct.append(followers)
        left.append(gone)
    labels = w.history_labels[: w.tick + 1]
    out = Story(
        stimulated=stim,
        t_on=t_on,
        t_off=t_off,
        led_after_t_on=[n - 1 for n in (s.recruits_after_t_on or recruits(partners[k_on], stim))],
        direct=direct,
        left=left,
        ends_at_t_off=chain_ends(partners[k_off], stim),
        led_at_t_off=[n - 1 for n in (s.recruits_at_t_off or recruits(partners[k_off], stim))],
        groups_at_t_off=groups_from_labels(labels[k_off]),
        groups_at_end=groups_from_labels(labels[-1]),
    )
    if len(stim) != 2:
        return out
    together = labels[:, stim[0]] == labels[:, stim[1]]
    apart = np.flatnonzero(~together[vr.tick_of(t_on) :])
    if not len(apart):
        return out
    k_apart = vr.tick_of(t_on) + int(apart[0])
    back = np.flatnonzero(together[k_apart:])
    met = (k_apart + int(back[0])) * w.dt if len(back) else None
    last = (k_apart + int(back[-1])) * w.dt if len(back) else None
    return dataclasses.replace(out, parted_s=k_apart * w.dt, met_again_s=met, last_together_s=last)


def report(vr: ViewedRun) -> list[str]:
    """The run's story in lines: who followed each stimulated robot just after t_on and when each left it, where
    the chains of leaders end at t_off, and when the stimulated robots' groups parted and met again."""
    st = story(vr)
    if st is None:
        stim = vr.stimulated
        return [
            f"stimulated robots {stim or 'none'}",
            "no robot sensed the stimulus in this run: there is nothing to follow",
        ]
    lines = [f"stimulated robots {st.stimulated}, stimulus {st.t_on:g}-{st.t_off:g} s"]
    for r, led, followers, gone in zip(st.stimulated, st.led_after_t_on, st.direct, st.left, strict=True):
        left = [f"{j} at {t:.1f} s ({f'for {to}' if to >= 0 else 'for no one'})" for j, t, to in gone]
        lines.append(
            f"robot {r}: {RECRUIT_AFTER_S:g} s after t_on it leads {led} robot{'s' if led != 1 else ''} "
            f"({len(followers)} directly: {followers or 'none'})"
            + (f"; left by {', '.join(left)}" if left else "; none of them leaves it")
        )
    ends = st.ends_at_t_off
    lines.append(
        f"at t_off the chains of leaders end at a stimulated robot for {ends[CHAIN_ENDS[0]]} robots, in a loop for "
        f"{ends[CHAIN_ENDS[1]]}, at no leader for {ends[CHAIN_ENDS[2]]}; "
        + ", ".join(f"robot {r} leads {n}" for r, n in zip(st.stimulated, st.led_at_t_off, strict=True))
    )
    lines.append(f"groups at t_off: {_groups_text(st.groups_at_t_off, st.stimulated)}")
    lines.append(f"groups at the end: {_groups_text(st.groups_at_end, st.stimulated)}")
    if len(st.stimulated) == 2:
        if st.parted_s is None:
            lines.append("the two stimulated robots are in one group from t_on to the end")
        elif st.met_again_s is None:
            lines.append(f"the two stimulated robots' groups part at {st.parted_s:.1f} s and do not meet again")
        else:
            lines.append(
                f"the two stimulated robots' groups part at {st.parted_s:.1f} s and meet again at "
                f"{st.met_again_s:.1f} s (last together at {st.last_together_s:.1f} s)"
            )
    return lines


def sizes(groups: list[list[int]]) -> str:
    """Groups as their sizes, largest first: "7 + 3"."""
    return " + ".join(str(len(g)) for g in sorted(groups, key=len, reverse=True))


def row(st: Story | None) -> dict[str, Any]:
    """A Story as one row of a study's table (`swarmsplit explain STUDY`)."""
    if st is None:
        return {}
    return {
        "led_after_t_on": " + ".join(map(str, st.led_after_t_on)),
        "led_at_t_off": " + ".join(map(str, st.led_at_t_off)),
        "no_leader_at_t_off": st.ends_at_t_off[CHAIN_ENDS[2]],
        "in_a_loop_at_t_off": st.ends_at_t_off[CHAIN_ENDS[1]],
        "groups_at_t_off": sizes(st.groups_at_t_off),
        "groups_at_end": sizes(st.groups_at_end),
        # the robots left in a group of one at the end (* stimulated): what "a lone robot" names
        "alone_at_end": " ".join(
            f"{g[0]}*" if g[0] in st.stimulated else str(g[0]) for g in st.groups_at_end if len(g) == 1
        ),
        "t_off_s": st.t_off,
        "parted_s": None if st.parted_s is None else round(st.parted_s, 1),
        "met_again_s": None if st.met_again_s is None else round(st.met_again_s, 1),
    }


def by_combination(rows: list[dict[str, Any]], keys: list[str]) -> list[dict[str, Any]]:
    """A study's rows (`row`, with its combination's `keys`) counted by combination: the runs and their outcomes,
    how many were still one group at t_off, the range of robots in no chain of leaders and in a loop at t_off, and
    the runs that ended with a robot alone (of them, with a stimulated robot alone)."""
    from swarmsplit.world.metrics import failure_counts

    groups: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(tuple(r.get(k) for k in keys), []).append(r)

    def spread(rs: list[dict[str, Any]], column: str) -> str:
        vs = [int(r[column]) for r in rs if r.get(column) is not None]
        return "" if not vs else f"{min(vs)}" if min(vs) == max(vs) else f"{min(vs)}-{max(vs)}"

    out = []
    for combo, rs in groups.items():
        told = [r for r in rs if "groups_at_t_off" in r]  # a run that did not complete tells nothing
        alone = [r for r in told if r.get("alone_at_end")]
        splits = sum(r.get("outcome") == "split" for r in rs)
        fails = failure_counts(r.get("outcome") for r in rs)
        out.append(
            {
                **dict(zip(keys, combo, strict=True)),
                "runs": len(rs),
                "outcomes": ", ".join(x for x in (f"{splits} split" if splits else "-", fails) if x != "-") or "-",
                "one_group_at_t_off": sum("+" not in str(r["groups_at_t_off"]) for r in told),
                "no_leader_at_t_off": spread(told, "no_leader_at_t_off"),
                "in_a_loop_at_t_off": spread(told, "in_a_loop_at_t_off"),
                "a_robot_alone_at_end": len(alone),
                "a_stimulated_robot_alone": sum("*" in str(r["alone_at_end"]) for r in alone),
            }
        )
    return out


def parted_figure(rows: list[dict[str, Any]], keys: list[str], out: Path) -> Path | None:
    """When each run's stimulated robots' groups first parted, against t_off, a row of points per combination of
    a study's table (`by_combination`'s): a run that split filled, one that did not hollow, one whose groups met
    again marked with a cross, and one whose groups never parted at the right edge. None when no run says."""
    told = [r for r in rows if r.get("t_off_s") is not None]
    if not told:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    combos = list(dict.fromkeys(tuple(r.get(k) for k in keys) for r in told))
    rel = [r["parted_s"] - r["t_off_s"] for r in told if r.get("parted_s") is not None]
    lo, hi = min([-20.0, *rel]), max([20.0, *rel])
    never = hi + 0.08 * (hi - lo)  # where a run whose groups never parted is drawn
    fig, ax = plt.subplots(figsize=(9, 1.2 + 0.45 * len(combos)))
    rng = np.random.default_rng(0)  # a fixed jitter: the same table, the same figure
    for y, combo in enumerate(combos):
        mine = [r for r in told if tuple(r.get(k) for k in keys) == combo]
        for r in mine:
            x = never if r.get("parted_s") is None else r["parted_s"] - r["t_off_s"]
            yy = y + rng.uniform(-0.25, 0.25)
            split = r.get("outcome") == "split"
            ax.plot(x, yy, "o", ms=5, color="tab:green" if split else "tab:red", mfc=None if split else "none")
            if r.get("met_again_s") is not None:
                ax.plot(x, yy, "x", ms=4, color="black")
    ax.axvline(0.0, color="grey", lw=1, ls="--")
    ax.axvline(never, color="grey", lw=0.5)
    ax.annotate("never", (never, -0.5), ha="center", va="bottom", fontsize=8, annotation_clip=False)
    ax.set_yticks(
        range(len(combos)), [", ".join(f"{k}={v}" for k, v in zip(keys, c, strict=True)) or "all" for c in combos]
    )
    ax.set_ylim(len(combos) - 0.5, -0.5)
    ax.set_xlabel("the stimulated robots' groups first parted, s after t_off (right edge: never)")
    ax.set_title("filled: split; hollow: did not; x: the groups met again", fontsize=9)
    fig.tight_layout()
    path = out / "parted.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def figure(vr: ViewedRun, out: Path, window: tuple[float, float] | None = None, heading: str | None = None) -> Path:
    """Four panels over `window` (default: t_on - 5 s to the end): in whose chain of leaders each robot is (or a
    loop of leaders); how
    excited each stimulated robot looks to the robots that hear it, against c*; how many robots each leads; and the
    number of the criterion's groups, with the ticks when the two stimulated robots share one."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    w, s, stim = vr.world, vr.summary, vr.stimulated
    dt, n = w.dt, w.n
    t_on, t_off = float(w.scenario.stimulus.t_on), float(w.scenario.stimulus.t_off)
    t0, t1 = window if window is not None else (t_on - 5.0, s.duration_s)
    k0, k1 = vr.tick_of(t0), vr.tick_of(t1) + 1
    ticks = np.arange(k0, min(k1, len(vr.views)))
    t = ticks * dt
    partners = w.history_partner[ticks]
    fig, axes = plt.subplots(4, 1, figsize=(10, 10), sharex=True, height_ratios=(3, 2, 1.4, 1.2))
    # panel 1: the stimulated robot each robot's chain of leaders reaches first (world/metrics.py: recruits)
    stop = set(stim)
    colours = np.zeros(partners.shape)  # k + 1: stim[k]'s chain; 0: at a robot that follows no one; -1: in a loop
    for row in range(len(ticks)):
        for i in range(n):
            j, looped = chain_end(partners[row], stop, i)
            colours[row, i] = stim.index(j) + 1 if j in stop else -1 if looped else 0
    axes[0].imshow(
        colours.T,
        aspect="auto",
        interpolation="nearest",
        cmap=ListedColormap(["0.45", "0.85", *[f"C{idx}" for idx in range(len(stim))]]),
        vmin=-1.5,
        vmax=len(stim) + 0.5,
        extent=(t[0], t[-1] + dt, n - 0.5, -0.5),
    )
    if n <= 40:
        axes[0].set_yticks(range(n), [f"{i}*" if i in stim else str(i) for i in range(n)], fontsize=7)
    axes[0].set_ylabel("robot (* stimulated)")
    names = ("blue", "orange", "green", "red")
    axes[0].set_title(
        "in whose chain of leaders each robot is: "
        + ", ".join(f"{name} robot {st}'s" for name, st in zip(names, stim, strict=False))
        + "; light grey no leader at its end, dark grey a loop of leaders",
        fontsize=9,
    )
    # panel 2: how excited the stimulated robots look to the others, against the most excited other neighbour
    others = np.full((len(ticks), n), np.nan)
    seen = {st: np.full((len(ticks), n), np.nan) for st in stim}
    for row, k in enumerate(ticks):
        for i, v in vr.views[k].items():
            rest = [nb[3] for nb in v.neighbours if int(nb[0]) not in stop and np.isfinite(nb[3])]
            if rest:
                others[row, i] = max(rest)
            for nb in v.neighbours:
                if int(nb[0]) in seen and i != int(nb[0]):
                    seen[int(nb[0])][row, i] = nb[3]
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "All-NaN slice")  # a tick where no one hears a stimulated robot: a gap
        for st in stim:
            axes[1].semilogy(t, np.clip(np.nanmedian(seen[st], axis=1), 1e-3, None), lw=1.4, label=f"c_j of robot {st}")
            # panel 1's chains: the robots in st's, itself not counted (world/metrics.py: recruits, less one)
            axes[2].plot(t, (colours == stim.index(st) + 1).sum(axis=1) - 1, label=f"led by robot {st}")
        axes[1].semilogy(
            t,
            np.clip(np.nanmedian(others, axis=1), 1e-3, None),
            lw=1.0,
            color="grey",
            label="the most excited unstimulated neighbour's c_j",
        )
    axes[1].set_title("perceived intensity, median over the robots that hear it", fontsize=9)
    if vr.c_star is not None:
        axes[1].axhline(vr.c_star, ls="--", color="k", lw=1, label=f"c* = {vr.c_star:.3g}")
    axes[1].legend(fontsize=7, loc="lower left")
    axes[1].set_ylabel("c_j (rad/s)")
    axes[2].set_ylabel("robots led")
    if stim:
        axes[2].legend(fontsize=8, loc="upper right")
    # panel 4: the criterion's groups (at its radius, docs/method.md, "Three ranges")
    labels = w.history_labels[ticks]
    count = np.array([len(set(row.tolist())) for row in labels])
    axes[3].step(t, count, where="post", color="k", lw=1.2, label="groups")
    if len(stim) == 2:
        together = labels[:, stim[0]] == labels[:, stim[1]]
        axes[3].fill_between(
            t, 0, count.max() + 0.5, where=together, step="post", color="C3", alpha=0.15,
            label=f"robots {stim[0]} and {stim[1]} in one group",
        )  # fmt: skip
    axes[3].set_ylim(0, count.max() + 0.5)
    axes[3].set_ylabel("groups")
    radius = s.group_radius_m
    axes[3].set_title(f"the criterion's groups{f' at {radius:.2f} m' if radius else ''}", fontsize=9)
    axes[3].legend(fontsize=7, loc="upper left")
    axes[3].set_xlabel("t (s)")
    for ax in axes:
        for edge in (t_on, t_off):
            if t[0] <= edge <= t[-1]:
                ax.axvline(edge, color="grey", lw=0.8)
    verdict = "split" if s.split else f"no split: {s.outcome}"
    fig.suptitle(f"{heading or title(s)}: {verdict}")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def markdown(table: Any) -> str:
    """A DataFrame as a markdown table (empty cells for what is missing)."""
    cols = [str(c) for c in table.columns]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for values in table.itertuples(index=False):
        lines.append("| " + " | ".join("" if _missing(v) else str(v) for v in values) + " |")
    return "\n".join(lines)


def _missing(v: Any) -> bool:
    return v is None or (isinstance(v, float) and math.isnan(v))
