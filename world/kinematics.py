"""Robot motion: exact unicycle integration from wheel speeds, and body contacts."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from swarmsplit.world import kernels

if TYPE_CHECKING:
    from swarmsplit.world.scenario import PlatformSection


def wheel_speeds_to_unicycle(
    left_rpm: np.ndarray, right_rpm: np.ndarray, platform: PlatformSection
) -> tuple[np.ndarray, np.ndarray]:
    # eq. 17-18 inverted: v = (v_R + v_L) / 2, w = (v_R - v_L) / l, wheel rim speeds from rpm
    m = platform.max_wheel_rpm  # np.minimum/maximum: the same values as np.clip, without its wrapper's cost
    vl = np.minimum(np.maximum(left_rpm, -m), m) / platform.rpm_per_mps
    vr = np.minimum(np.maximum(right_rpm, -m), m) / platform.rpm_per_mps
    return 0.5 * (vr + vl), (vr - vl) / platform.wheel_base_m


def integrate_unicycle(pose: np.ndarray, v: np.ndarray, w: np.ndarray, dt: float) -> np.ndarray:
    # eq. 1: x' = v cos th, y' = v sin th, th' = w, integrated exactly over dt for constant (v, w)
    return kernels.integrate_unicycle(
        np.ascontiguousarray(pose, dtype=np.float64),
        np.ascontiguousarray(v, dtype=np.float64),
        np.ascontiguousarray(w, dtype=np.float64),
        float(dt),
    )


def close_pairs(xy: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs (i < j) of points closer than `radius`, via a uniform grid (cost grows with neighbours)."""
    return kernels.close_pairs(np.ascontiguousarray(xy, dtype=np.float64), float(radius))


CONTACT_GAP_M = 1e-4  # bodies closer than this (0.1 mm) at the end of a tick touch: the contacts counted


def resolve_contacts(xy: np.ndarray, robot_radius: float, iterations: int = 8) -> np.ndarray:
    """Push overlapping bodies apart symmetrically; returns the new positions."""
    return kernels.resolve_contacts(np.ascontiguousarray(xy, dtype=np.float64), 2.0 * robot_radius, iterations)


def touching(xy: np.ndarray, robot_radius: float) -> set[tuple[int, int]]:
    """The pairs (i < j) whose bodies touch: centres within 2r + CONTACT_GAP_M (what a reader of the trajectory
    counts as a contact, and what the summary's collisions and contact_ticks count)."""
    i, j = close_pairs(xy, 2.0 * robot_radius + CONTACT_GAP_M)
    return set(zip(i.tolist(), j.tolist(), strict=True))
