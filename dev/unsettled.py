"""Why a run is "not settled": its least settled robot over the last 10 s (world/metrics.py, `omega_settled`), its
largest turn there and what it perceived on the ticks around it (its leader, the size of its position term of eq. 11
against the others, its nearest neighbours' range estimates against their true distances), and how far apart the
final groups are at the end.

The run is made in this process with each robot's own controller and every robot's `View` of every tick, as
`swarmsplit explain` makes it (tools/review/explain.py; the same bits as the robot processes).

    python -m dev.unsettled --preset robust --scenario real_board --seed 438
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from dev.viewed import views_of_run
from swarmsplit.runtime.typed_toml import ConfigError
from swarmsplit.world.metrics import OMEGA_WINDOW_S, groups_from_labels, omega_window_ticks


def least_settled(omega: np.ndarray, dt: float) -> tuple[int, np.ndarray]:
    """The robot whose mean |w| over the last OMEGA_WINDOW_S is largest, and every robot's mean |w| there."""
    per_robot = np.abs(omega[-omega_window_ticks(dt) :]).mean(axis=0)
    return int(np.argmax(per_robot)), per_robot


def report(preset: str, scenario: str | None, seed: int) -> str:
    """The run's least settled robot, its largest turn and the ticks around it, and the final groups' gap."""
    vr = views_of_run(preset, scenario, seed)
    world, views = vr.world, vr.views
    dt, omega, pose = world.dt, world.history_omega, world.history_pose
    i, per_robot = least_settled(omega, dt)
    ticks = len(omega)
    first = ticks - omega_window_ticks(dt)
    k = first + int(np.argmax(np.abs(omega[first:, i])))
    lines = [
        f"robot {i}: mean |w| {per_robot[i]:.3f} rad/s over the last {OMEGA_WINDOW_S:.0f} s; its largest turn "
        f"{omega[k, i]:+.2f} rad/s at {k * dt:.1f} s"
    ]
    for kk in range(max(0, k - 4), min(ticks, k + 3)):
        v = views[kk].get(i)
        if v is None:
            continue
        size = [float(np.hypot(v.terms[2 * j], v.terms[2 * j + 1])) for j in range(5)]  # h, p, d, s, a
        true = np.hypot(*(pose[kk, :, :2] - pose[kk, i, :2]).T)
        near = sorted(v.neighbours, key=lambda n: n[1])[:2]
        seen = ", ".join(f"{n[0]} read {n[1]:.3f} m (true {true[n[0]]:.3f})" for n in near)
        lines.append(
            f"  {kk * dt:7.2f} s  w {omega[kk, i]:+.2f}  leader {v.leader:2d}  |p| {size[1]:.2f} "
            f"(|h| {size[0]:.2f}, |d| {size[2]:.2f})  {seen}"
        )
    groups = groups_from_labels(world.history_labels[-1])
    if len(groups) >= 2:
        xy = pose[-1, :, :2]
        gap = min(float(np.hypot(*(xy[a] - xy[b]))) for a in groups[0] for b in groups[1])
        lines.append(f"final groups {groups}: {gap:.2f} m apart at the closest")
    return "\n".join(lines)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--preset", default="robust")
    p.add_argument("--scenario", default=None, help="paper (default) or real_board")
    p.add_argument("--seed", type=int, required=True)
    args = p.parse_args()
    try:
        print(report(args.preset, args.scenario, args.seed))
    except ConfigError as e:  # a preset or scenario that does not load: one line, as the CLI says it
        print(f"unsettled: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
