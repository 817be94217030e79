"""Figures in the style of the paper's Fig. 4 (trajectories), Fig. 5 (headings) and Fig. 6 (angular velocities),
and the flock's polarization over time: every robot coloured by its final subgroup, the legend (beside the axes,
never over the data) saying which colour is which group, the stimulus window shaded.

Everything is drawn from a run directory's `trajectory.npz` and `summary.json`: true state only.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from swarmsplit.world.summary import RunSummary, read_summary

COLORS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f"]


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def load_run(run_dir: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    traj = dict(np.load(run_dir / "trajectory.npz"))
    summary = read_summary(run_dir)
    return traj, summary


def group_color_of(summary: RunSummary, n: int) -> list[str]:
    """Each robot's colour: the colour of its final subgroup."""
    colors = ["#333333"] * n
    for g, members in enumerate(summary.final_groups):
        for rid in members:
            colors[rid] = COLORS[g % len(COLORS)]
    return colors


def _window(ax: Any, summary: RunSummary) -> None:
    sc = summary.stimulus_window or {}
    t_on, t_off = sc.get("t_on"), sc.get("t_off")
    if t_on is not None and t_off is not None and t_on < summary.duration_s:
        ax.axvspan(t_on, min(t_off, summary.duration_s), color="#f4c542", alpha=0.25, lw=0, label="stimulus")


def group_handles(summary: RunSummary) -> list[Any]:
    """One legend entry per final subgroup, in its colour: its size and its stimulated robot."""
    from matplotlib.lines import Line2D

    stim = set(summary.stimulated or [])
    out = []
    for g, members in enumerate(summary.final_groups):
        led = sorted(stim.intersection(members))
        who = f", stimulated {', '.join(map(str, led))}" if led else ""
        out.append(
            Line2D(
                [],
                [],
                color=COLORS[g % len(COLORS)],
                lw=2,
                label=f"group {g + 1}: {len(members)} robot{'s' if len(members) != 1 else ''}{who}",
            )
        )
    return out


def _legend(ax: Any, extra: list[Any] | None = None) -> None:
    """The legend beside the axes, on the right: the groups' colours, and what else the panel draws."""
    handles = [*ax.get_legend_handles_labels()[0], *(extra or [])]
    if handles:
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)


def _break_wraps(values: np.ndarray, jump: float) -> np.ndarray:
    """Insert NaN where a wrapped series jumps, so lines are not drawn across the wrap."""
    out = values.astype(float).copy()
    out[1:][np.abs(np.diff(values)) > jump] = np.nan
    return out


def fig4_trajectories(traj: dict[str, np.ndarray], summary: RunSummary, path: Path) -> None:
    plt = _plt()
    pose, t = traj["pose"], traj["t"]
    n = pose.shape[1]
    colors = group_color_of(summary, n)
    win = summary.stimulus_window or {}
    on = t >= win.get("t_on", np.inf)
    during = on & (t < win.get("t_off", np.inf))
    fig, ax = plt.subplots(figsize=(7, 6), dpi=120)
    for i in range(n):
        ax.plot(pose[:, i, 0], pose[:, i, 1], color=colors[i], lw=0.8, alpha=0.8)
        if during.any():
            ax.plot(pose[during, i, 0], pose[during, i, 1], color=colors[i], lw=2.2)
        ax.plot(*pose[0, i, :2], "o", color=colors[i], ms=4, mfc="white")
        ax.plot(*pose[-1, i, :2], "o", color=colors[i], ms=5)
    for rid in summary.stimulated or []:
        ax.annotate(f"stimulated {rid}", pose[-1, rid, :2], textcoords="offset points", xytext=(5, 5), fontsize=8)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    sizes = "+".join(str(len(g)) for g in summary.final_groups)
    ax.set_title(
        f"Trajectories (Fig. 4): {summary.robots} robots, preset {summary.preset}, seed {summary.seed}\n"
        f"final groups {sizes}, split {'yes' if summary.split else 'no'}",
        fontsize=9,
    )
    from matplotlib.lines import Line2D

    marks = [
        Line2D([], [], marker="o", ls="", color="#555555", mfc="white", label="start"),
        Line2D([], [], marker="o", ls="", color="#555555", label="end"),
        Line2D([], [], color="#555555", lw=2.2, label="during the stimulus"),
    ]
    _legend(ax, group_handles(summary) + marks)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def fig5_headings(traj: dict[str, np.ndarray], summary: RunSummary, path: Path) -> None:
    plt = _plt()
    pose, t = traj["pose"], traj["t"]
    colors = group_color_of(summary, pose.shape[1])
    fig, ax = plt.subplots(figsize=(8, 4), dpi=120)
    _window(ax, summary)
    for i in range(pose.shape[1]):
        ax.plot(t, _break_wraps(np.degrees(pose[:, i, 2]), 180.0), color=colors[i], lw=0.9)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("heading (deg)")
    ax.set_ylim(-180, 180)
    ax.set_yticks(range(-180, 181, 90))
    ax.set_title("Headings (Fig. 5), coloured by final subgroup", fontsize=9)
    _legend(ax, group_handles(summary))
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def fig6_omega(traj: dict[str, np.ndarray], summary: RunSummary, path: Path) -> None:
    plt = _plt()
    omega, t = traj["omega"], traj["t"][1:]
    colors = group_color_of(summary, omega.shape[1])
    fig, ax = plt.subplots(figsize=(8, 4), dpi=120)
    _window(ax, summary)
    for i in range(omega.shape[1]):
        ax.plot(t, omega[:, i], color=colors[i], lw=0.7)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("angular velocity (rad/s)")
    ax.set_title(
        f"Angular velocities (Fig. 6); mean abs(w) over the last 10 s: {summary.mean_abs_omega_final:.3f} rad/s",
        fontsize=9,
    )
    _legend(ax, group_handles(summary))
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def fig_polarization(traj: dict[str, np.ndarray], summary: RunSummary, path: Path) -> None:
    """The swarm's polarization, and each final subgroup's (its members as at the end), over time."""
    from swarmsplit.world.metrics import POLARIZATION_MIN

    plt = _plt()
    pose, t = traj["pose"], traj["t"]
    c, s = np.cos(pose[:, :, 2]), np.sin(pose[:, :, 2])
    fig, ax = plt.subplots(figsize=(8, 3.2), dpi=120)
    _window(ax, summary)
    ax.plot(t, np.hypot(c.mean(axis=1), s.mean(axis=1)), color="#222222", lw=1.4, label="the whole swarm")
    for g, members in enumerate(summary.final_groups):
        m = list(members)
        ax.plot(t, np.hypot(c[:, m].mean(axis=1), s[:, m].mean(axis=1)), color=COLORS[g % len(COLORS)], lw=1.0)
    ax.axhline(POLARIZATION_MIN, color="#999999", lw=0.8, ls="--", label=f"the criterion's {POLARIZATION_MIN:g}")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("polarization")
    ax.set_ylim(0, 1.02)
    ax.set_title("Polarization: the swarm's, and each final subgroup's", fontsize=9)
    _legend(ax, group_handles(summary))
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def make_figures(run_dir: Path) -> list[Path]:
    """The paper's three figures of one run and its polarization, as PNG files in the run directory."""
    traj, summary = load_run(run_dir)
    out = [
        run_dir / "fig4_trajectories.png",
        run_dir / "fig5_headings.png",
        run_dir / "fig6_omega.png",
        run_dir / "polarization.png",
    ]
    fig4_trajectories(traj, summary, out[0])
    fig5_headings(traj, summary, out[1])
    fig6_omega(traj, summary, out[2])
    fig_polarization(traj, summary, out[3])
    return out
