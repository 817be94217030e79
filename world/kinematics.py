"""Robot motion: exact unicycle integration from wheel speeds, and body contacts."""

from __future__ import annotations

import numpy as np

from bus_schema.platform import Platform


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
    n = len(xy)
    if n < 2:
        empty = np.empty(0, dtype=np.int64)
        return empty, empty
    if n <= 64:
        d2 = ((xy[:, None, :] - xy[None, :, :]) ** 2).sum(-1)
        i, j = np.nonzero(d2 < radius * radius)  # row-major, as np.triu(...) would give them
        keep = i < j
        return i[keep], j[keep]
    cell = np.floor(xy / radius).astype(np.int64)
    cell -= cell.min(axis=0)
    width = int(cell[:, 1].max()) + 3
    key = (cell[:, 0] + 1) * width + (cell[:, 1] + 1)
    order = np.argsort(key, kind="stable")
    sorted_keys = key[order]
    cells = (int(cell[:, 0].max()) + 3) * width + 1  # every key and every neighbouring cell's key is below this
    # where each cell's points start in the sorted order: one search for the whole grid when it is small
    start = np.searchsorted(sorted_keys, np.arange(cells + 1)) if cells <= 16 * n + 4096 else None
    ii, jj = [], []
    for ox in (-1, 0, 1):
        for oy in (-1, 0, 1):
            target = key + ox * width + oy
            if start is not None:
                lo, hi = start[target], start[target + 1]
            else:
                lo = np.searchsorted(sorted_keys, target, side="left")
                hi = np.searchsorted(sorted_keys, target, side="right")
            counts = hi - lo
            if counts.sum() == 0:
                continue
            src = np.repeat(np.arange(n), counts)
            starts = np.repeat(lo, counts)
            offs = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
            dst = order[starts + offs]
            ii.append(src)
            jj.append(dst)
    i = np.concatenate(ii)
    j = np.concatenate(jj)
    keep = i < j
    i, j = i[keep], j[keep]
    x, y = xy[:, 0], xy[:, 1]
    dx, dy = x[i] - x[j], y[i] - y[j]
    near = dx * dx + dy * dy < radius * radius
    return i[near], j[near]


def resolve_contacts(
    xy: np.ndarray, robot_radius: float, iterations: int = 8
) -> tuple[np.ndarray, set[tuple[int, int]]]:
    """Push overlapping bodies apart symmetrically; returns new positions and the pairs in contact."""
    xy = xy.copy()
    touching: set[tuple[int, int]] = set()
    min_d = 2.0 * robot_radius
    for _ in range(iterations):
        i, j = close_pairs(xy, min_d)
        if len(i) == 0:
            break
        touching.update(zip(i.tolist(), j.tolist(), strict=True))
        delta = xy[j] - xy[i]
        dist = np.linalg.norm(delta, axis=1)
        normal = np.where((dist > 1e-12)[:, None], delta / np.maximum(dist, 1e-12)[:, None], [1.0, 0.0])
        push = 0.5 * (min_d - dist + 1e-9)[:, None] * normal
        np.add.at(xy, i, -push)
        np.add.at(xy, j, push)
    return xy, touching
