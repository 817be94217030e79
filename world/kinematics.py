"""Robot motion: exact unicycle integration from wheel speeds, and body contacts."""

from __future__ import annotations

import numpy as np

from bus_schema.platform import Platform
from world import kernels


def wheel_speeds_to_unicycle(
    left_rpm: np.ndarray, right_rpm: np.ndarray, platform: Platform
) -> tuple[np.ndarray, np.ndarray]:
    # eq. 17-18 inverted: v = (v_R + v_L) / 2, w = (v_R - v_L) / l, wheel rim speeds from rpm
    m = platform.max_wheel_rpm  # np.minimum/maximum: the same values as np.clip, without its wrapper's cost
    vl = np.minimum(np.maximum(left_rpm, -m), m) / platform.rpm_per_mps
    vr = np.minimum(np.maximum(right_rpm, -m), m) / platform.rpm_per_mps
    return 0.5 * (vr + vl), (vr - vl) / platform.wheel_base_m


def integrate_unicycle(pose: np.ndarray, v: np.ndarray, w: np.ndarray, dt: float) -> np.ndarray:
    # eq. 1: x' = v cos th, y' = v sin th, th' = w, integrated exactly over dt for constant (v, w)
    x, y, th = pose[:, 0], pose[:, 1], pose[:, 2]
    dth = w * dt
    small = np.abs(dth) < 1e-9
    safe_w = np.where(small, 1.0, w)
    dx = np.where(small, v * dt * np.cos(th + 0.5 * dth), v / safe_w * (np.sin(th + dth) - np.sin(th)))
    dy = np.where(small, v * dt * np.sin(th + 0.5 * dth), -v / safe_w * (np.cos(th + dth) - np.cos(th)))
    out = np.empty_like(pose)
    out[:, 0] = x + dx
    out[:, 1] = y + dy
    out[:, 2] = np.angle(np.exp(1j * (th + dth)))
    return out


def close_pairs(xy: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs (i < j) of points closer than `radius`, via a uniform grid (cost grows with neighbours)."""
    return kernels.close_pairs(np.ascontiguousarray(xy, dtype=np.float64), float(radius))


def resolve_contacts(
    xy: np.ndarray, robot_radius: float, iterations: int = 8
) -> tuple[np.ndarray, set[tuple[int, int]]]:
    """Push overlapping bodies apart symmetrically; returns new positions and the pairs in contact."""
    out, i, j = kernels.resolve_contacts(np.ascontiguousarray(xy, dtype=np.float64), 2.0 * robot_radius, iterations)
    return out, set(zip(i.tolist(), j.tolist(), strict=True))
