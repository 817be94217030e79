"""Flock metrics from true state, shared by the world's summary, the recording and every tool.

Group: connected component of the "within R" graph on true positions, R the controller's neighbourhood (two
groups are independent when no robot of one is a neighbour of another: docs/method.md, "Three ranges").
Polarization: norm of the mean heading unit vector. The `split` verdict is the paper's four claims over time
(docs/reproduction.md, "The split criterion"): one aligned group at t_on; at the end one group per stimulus
direction, each with exactly one stimulated robot and at least 2 robots, whose headings had already parted by
t_off; over the last 20 s, sampled every second, the membership unchanged, every group polarized (>= 0.9) and
the groups' mean headings at least 30 degrees apart at every sample; every robot settled (its own mean |w|
over the last 10 s below 0.1 rad/s). Two stricter checks of the project's own are reported beside it
(`split_strict`): the stimulated robots apart for good before the stimulus ended, and the groups' centroids
further apart at the end than at the window's start.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from swarmsplit.runtime import detmath
from swarmsplit.world import kernels
from swarmsplit.world.kinematics import close_pairs

POLARIZATION_MIN = 0.9
STABLE_WINDOW_S = 20.0  # the window of the final checks, sampled every SAMPLE_S
SAMPLE_S = 1.0
OMEGA_WINDOW_S = 10.0
OMEGA_MAX = 0.1  # rad/s, every robot's own mean |w| over the last OMEGA_WINDOW_S
MIN_GROUP_SIZE = 2
HEADINGS_APART_DEG = 30.0


def omega_window_ticks(dt: float) -> int:
    """The ticks of the last OMEGA_WINDOW_S, over which every robot's mean |w| is read ("every robot settled")."""
    return max(1, int(round(OMEGA_WINDOW_S / dt)))


def group_labels(xy: np.ndarray, radius: float) -> np.ndarray:
    """Canonical component labels: each robot gets the smallest id of its group."""
    return labels_from_pairs(len(xy), *close_pairs(xy, radius))


def labels_from_pairs(n: int, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """`group_labels` from the graph's edges (i, j): each of the n nodes gets the smallest id of its component."""
    return kernels.component_labels(n, np.asarray(i, dtype=np.int64), np.asarray(j, dtype=np.int64))


def groups_from_labels(labels: np.ndarray) -> list[list[int]]:
    """Groups as sorted id lists, ordered by their smallest id."""
    out: dict[int, list[int]] = {}
    for rid, lab in enumerate(labels.tolist()):
        out.setdefault(lab, []).append(rid)
    return [out[k] for k in sorted(out)]


def _heading_sums(theta: np.ndarray) -> tuple[float, float]:
    """sum cos and sum sin of the headings, in order, by the deterministic functions (world/kernels.py)."""
    theta = np.ascontiguousarray(theta, dtype=np.float64).ravel()
    return kernels.heading_sums(theta, np.arange(len(theta)))


def mean_heading(theta: np.ndarray) -> float:
    """Direction of the mean heading vector (radians, world frame): where the flock is going."""
    sc, ss = _heading_sums(theta)
    return detmath.atan2(ss, sc)


def polarization(theta: np.ndarray) -> float:
    """|mean of e^{i theta}|: 1 when all headings agree, about 0 when random."""
    n = len(theta)
    if n == 0:
        return float("nan")
    sc, ss = _heading_sums(theta)
    return math.hypot(sc / n, ss / n)


def min_separation_deg(headings_deg: list[float]) -> float:
    """The smallest angle between any two of these headings (degrees, on the circle)."""
    out = 360.0
    for a in range(len(headings_deg)):
        for b in range(a + 1, len(headings_deg)):
            d = abs(headings_deg[a] - headings_deg[b]) % 360.0
            out = min(out, min(d, 360.0 - d))
    return out


# A run that did not split, by the first criterion of the headline it fails in this order (docs/reproduction.md,
# "The split criterion"): what a reader of a sweep wants to know is which way it failed, not every check at once.
OUTCOMES = (
    ("aligned_single_group_at_t_on", "not aligned at t_on"),
    ("groups_of_at_least_two", "a lone robot"),
    ("one_group_per_direction", "not two groups"),
    ("one_stimulated_robot_per_group", "stimulated robots together"),
    ("omega_settled", "not settled"),
    ("subgroups_formed_by_t_off", "headings not apart at t_off"),
    ("groups_head_apart", "groups heading together"),
    ("groups_polarized", "groups not polarized"),
    ("membership_stable", "membership not stable"),
)
# Outcomes as an older version named them, read as they are named now (a summary.json or results.csv made before):
# a lone robot was "(9-1)" whatever the number of robots.
RENAMED_OUTCOMES = {"a lone robot (9-1)": "a lone robot"}


def outcome_named_now(name: str) -> str:
    """An outcome as this version names it, whatever version wrote it (RENAMED_OUTCOMES)."""
    return RENAMED_OUTCOMES.get(name, name)


def failure_counts(outcomes: Iterable[str | None]) -> str:
    """'3 not settled, 1 a lone robot': the runs that did not split, by outcome, an older name of one read as it
    is named now ("-" for none)."""
    counts: dict[str, int] = {}
    for o in (outcome_named_now(o) if o else o for o in outcomes):
        if o != "split":
            counts[o or "unknown"] = counts.get(o or "unknown", 0) + 1
    return ", ".join(f"{n} {o}" for o, n in sorted(counts.items(), key=lambda kv: (-kv[1], kv[0]))) or "-"


HEADLINE = tuple(key for key, _ in OUTCOMES)  # the paper's four claims: `split`
STRICT = ("split_during_stimulus", "groups_moving_apart")  # the project's own, reported beside it: `split_strict`


def outcome(checks: dict[str, bool], final_groups: int, *, reached_t_on: bool = True) -> str:
    """One word for a run: 'split', 'one flock' (no split at all), 'ended before t_on' (too short to tell), or
    the first criterion of the headline it fails (OUTCOMES)."""
    if all(checks.get(key, True) for key in HEADLINE):
        return "split"
    if not reached_t_on:
        return "ended before t_on"
    if final_groups == 1 and checks.get("aligned_single_group_at_t_on", True):
        return "one flock"
    return next((label for key, label in OUTCOMES if not checks.get(key, True)), "not split")


@dataclass(frozen=True, slots=True)
class SplitReport:
    """The split verdict with every criterion, for `summary.json`."""

    split: bool  # the paper's four claims (HEADLINE)
    checks: dict[str, bool]  # every check, the headline's and the strict ones
    split_time_s: float | None
    polarization_at_stimulus: float | None
    groups_at_stimulus: list[list[int]] | None
    final_groups: list[list[int]]
    final_group_polarization: list[float]
    final_group_headings_deg: list[float]
    final_polarization: float
    mean_abs_omega_final: float
    stable_last_s: float
    max_robot_abs_omega_final: float = 0.0  # the least settled robot's own mean |w| over the last 10 s
    min_group_polarization_window: float | None = None  # over the window's samples, the least polarized group
    min_heading_separation_window_deg: float | None = None  # over the window's samples, the closest two groups
    centroid_separation_m: tuple[float, float] | None = None  # the closest two groups' centroids, window start/end
    split_strict: bool = False  # the headline and the project's stricter checks (STRICT)
    heading_separation_at_t_off_deg: float | None = None  # the final groups' closest two headings at t_off

    def as_dict(self) -> dict:
        return {
            "split": self.split,
            "split_strict": self.split_strict,
            "outcome": outcome(
                self.checks, len(self.final_groups), reached_t_on=self.polarization_at_stimulus is not None
            ),
            "split_checks": self.checks,
            "split_time_s": self.split_time_s,
            "polarization_at_stimulus": self.polarization_at_stimulus,
            "groups_at_stimulus": self.groups_at_stimulus,
            "final_groups": self.final_groups,
            "final_group_polarization": self.final_group_polarization,
            "final_group_headings_deg": self.final_group_headings_deg,
            "final_polarization": self.final_polarization,
            "mean_abs_omega_final": self.mean_abs_omega_final,
            "max_robot_abs_omega_final": self.max_robot_abs_omega_final,
            "min_group_polarization_window": self.min_group_polarization_window,
            "min_heading_separation_window_deg": self.min_heading_separation_window_deg,
            "centroid_separation_m": list(self.centroid_separation_m) if self.centroid_separation_m else None,
            "heading_separation_at_t_off_deg": self.heading_separation_at_t_off_deg,
            "stable_last_s": self.stable_last_s,
        }


RECRUIT_AFTER_S = 1.0  # recruitment is read this long after t_on (the pairing forest has formed by then)


def chain_end(partners: Any, stop: Any, i: int) -> tuple[int, bool]:
    """Where robot i's chain of leaders (`partners[j]`, -1 for none) ends: at the first robot in `stop`, or at
    the last one before it leaves the robots or comes back on itself; and whether it came back on itself."""
    n = len(partners)
    j, seen = i, set()
    while j not in stop and 0 <= partners[j] < n and j not in seen:
        seen.add(j)
        j = int(partners[j])
    return j, j in seen


def recruits(partners: np.ndarray, stimulated: list[int]) -> list[int]:
    """For each stimulated robot, how many robots it leads (itself included): those whose chain of
    leaders (`partners[i]`, -1 for none) reaches it before any other stimulated robot."""
    counts = dict.fromkeys(stimulated, 0)
    for i in range(len(partners)):
        j, _ = chain_end(partners, counts, i)
        if j in counts:
            counts[j] += 1
    return [counts[s] for s in stimulated]


def geometry_at(pose: np.ndarray, dt: float, t: float, stimulated: list[int] | None) -> dict[str, float | None]:
    """The flock's mean heading (world frame, degrees) at time t and, for two stimulated robots, their
    distance: where the stimulus found the flock, to relate outcomes to the flock's heading."""
    k = int(round(t / dt))
    out: dict[str, float | None] = {"flock_heading_at_t_on_deg": None, "stimulated_separation_m": None}
    if not 0 <= k < len(pose):
        return out
    theta = pose[k, :, 2]
    out["flock_heading_at_t_on_deg"] = math.degrees(mean_heading(theta))
    if stimulated is not None and len(stimulated) == 2:
        a, b = stimulated
        out["stimulated_separation_m"] = math.hypot(*(pose[k, a, :2] - pose[k, b, :2]).tolist())
    return out


def recruitment(
    partners: np.ndarray, dt: float, t_on: float, t_off: float, stimulated: list[int] | None
) -> dict[str, Any]:
    """Robots led by each stimulated robot (through the pairing chains) in the last tick before t_on, 1 s
    after t_on and at t_off: a stimulated robot that recruits no one has failed at once; one whose count
    falls by t_off lost followers. Also how many robots follow someone in the last tick before t_on."""
    out: dict[str, Any] = {
        "recruits_before_t_on": None,
        "recruits_after_t_on": None,
        "recruits_at_t_off": None,
        "paired_before_t_on": None,
    }
    if not stimulated or len(partners) == 0:
        return out
    k_on = int(round(t_on / dt))
    ticks = {
        "recruits_before_t_on": k_on - 1,
        "recruits_after_t_on": int(round((t_on + RECRUIT_AFTER_S) / dt)),
        "recruits_at_t_off": int(round((t_off - dt) / dt)),
    }
    for key, k in ticks.items():
        if 0 <= k < len(partners):
            out[key] = recruits(partners[k], stimulated)
    if 0 <= k_on - 1 < len(partners):
        out["paired_before_t_on"] = int(np.count_nonzero(partners[k_on - 1] >= 0))
    return out


def window_samples(ticks: int, dt: float) -> list[int]:
    """The ticks of the final window's samples: every SAMPLE_S over the last STABLE_WINDOW_S, the last tick last
    (fewer when the run is shorter)."""
    step = max(1, int(round(SAMPLE_S / dt)))
    first = max(0, ticks - int(round(STABLE_WINDOW_S / dt)))
    return list(range(ticks, first - 1, -step))[::-1]


def _centroid(xy: np.ndarray) -> tuple[float, float]:
    n = len(xy)
    return math.fsum(xy[:, 0].tolist()) / n, math.fsum(xy[:, 1].tolist()) / n


def _closest_centroids(xy: np.ndarray, groups: list[list[int]]) -> float:
    """The distance between the two closest groups' centroids."""
    cs = [_centroid(xy[g]) for g in groups]
    return min(math.hypot(a[0] - b[0], a[1] - b[1]) for i, a in enumerate(cs) for b in cs[i + 1 :])


def evaluate_split(
    *,
    labels: np.ndarray,
    pose: np.ndarray,
    omega: np.ndarray,
    dt: float,
    t_on: float,
    t_off: float,
    stimulated: list[int] | None,
    directions: int,
) -> SplitReport:
    """Split verdict from per-tick history: labels of shape (T+1, N), poses (T+1, N, 3), omega (T, N)."""
    theta = pose[:, :, 2]
    ticks = labels.shape[0] - 1
    k_on = int(round(t_on / dt))
    final = labels[-1]
    final_groups = groups_from_labels(final)
    final_pol = [polarization(theta[-1][g]) for g in final_groups]
    headings = [math.degrees(mean_heading(theta[-1][g])) for g in final_groups]

    have_on = k_on <= ticks
    pol_on = polarization(theta[k_on]) if have_on else None
    groups_on = groups_from_labels(labels[k_on]) if have_on else None

    # stability: how long the final partition has held
    same = np.all(labels == final[None, :], axis=1)
    changed = np.flatnonzero(~same)
    stable_from = int(changed[-1]) + 1 if len(changed) else 0
    stable_last_s = (ticks - stable_from) * dt

    # settled: every robot's own mean |w| over the last 10 s, and the swarm's
    w_ticks = omega_window_ticks(dt)
    window_w = np.abs(omega[-w_ticks:])
    per_robot = [math.fsum(col.tolist()) / len(col) for col in window_w.T] if omega.size else [0.0]
    mean_w = math.fsum(window_w.ravel().tolist()) / window_w.size if omega.size else 0.0

    # over the window, at every sampled second: each final group's polarization, their headings' separation and
    # (start and end) the distance of their centroids
    samples = window_samples(ticks, dt)
    several = len(final_groups) >= 2
    pol_window = min(polarization(theta[k][g]) for k in samples for g in final_groups)
    sep_window = (
        min(min_separation_deg([math.degrees(mean_heading(theta[k][g])) for g in final_groups]) for k in samples)
        if several
        else None
    )
    centroids = (
        (
            _closest_centroids(pose[samples[0], :, :2], final_groups),
            _closest_centroids(pose[samples[-1], :, :2], final_groups),
        )
        if several
        else None
    )

    # the paper's claim that the subgroups form under the stimulus: the final groups' headings already apart at
    # t_off (their members as at the end, their headings as at t_off)
    k_off = int(round(t_off / dt))
    sep_off = (
        min_separation_deg([math.degrees(mean_heading(theta[k_off][g])) for g in final_groups])
        if several and have_on and k_off <= ticks
        else None
    )

    split_time = None
    if stimulated and have_on and len(stimulated) >= 2:
        sep = np.array([len(set(lab[stimulated].tolist())) == len(stimulated) for lab in labels])
        not_sep = np.flatnonzero(~sep[k_on:])
        if sep[-1]:
            first = k_on + (int(not_sep[-1]) + 1 if len(not_sep) else 0)
            split_time = first * dt

    stim = set(stimulated or [])
    checks = {
        "aligned_single_group_at_t_on": bool(
            have_on and len(groups_on or []) == 1 and (pol_on or 0.0) >= POLARIZATION_MIN
        ),
        "one_group_per_direction": len(final_groups) == directions,
        "one_stimulated_robot_per_group": bool(stim) and all(len(stim.intersection(g)) == 1 for g in final_groups),
        "groups_of_at_least_two": all(len(g) >= MIN_GROUP_SIZE for g in final_groups),
        "groups_polarized": pol_window >= POLARIZATION_MIN,
        "groups_head_apart": sep_window is not None and sep_window >= HEADINGS_APART_DEG - 1e-9,
        "groups_moving_apart": centroids is not None and centroids[1] > centroids[0],
        "membership_stable": stable_last_s >= STABLE_WINDOW_S - 1e-9,
        "omega_settled": max(per_robot) < OMEGA_MAX,
        "subgroups_formed_by_t_off": sep_off is not None and sep_off >= HEADINGS_APART_DEG - 1e-9,
        "split_during_stimulus": split_time is not None and split_time <= t_off + 1e-9,
    }
    split = all(checks[key] for key in HEADLINE)
    return SplitReport(
        split=split,
        split_strict=split and all(checks[key] for key in STRICT),
        heading_separation_at_t_off_deg=sep_off,
        checks=checks,
        split_time_s=split_time,
        polarization_at_stimulus=pol_on,
        groups_at_stimulus=groups_on,
        final_groups=final_groups,
        final_group_polarization=final_pol,
        final_group_headings_deg=headings,
        final_polarization=polarization(theta[-1]),
        mean_abs_omega_final=mean_w,
        stable_last_s=stable_last_s,
        max_robot_abs_omega_final=max(per_robot),
        min_group_polarization_window=pol_window,
        min_heading_separation_window_deg=sep_window,
        centroid_separation_m=centroids,
    )
