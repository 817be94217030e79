"""The external stimulus: who senses it, when, and what their board delivers (eq. 14, 19-20)."""

from __future__ import annotations

import math

import numpy as np

from swarmsplit.runtime import detmath


def edge_robots(xy: np.ndarray, vectors: np.ndarray) -> list[int]:
    """For each stimulus direction, the robot furthest along it from the centroid, distinct robots
    (docs/method.md, "Which robots sense the stimulus")."""
    n = len(xy)
    # the centroid and the projections by sums in order (math.fsum: exactly rounded), not a BLAS product whose
    # kernel, and so its last bit, depends on the CPU
    cx, cy = math.fsum(xy[:, 0].tolist()) / n, math.fsum(xy[:, 1].tolist()) / n
    chosen: list[int] = []
    for vx, vy in np.asarray(vectors, dtype=float).tolist():
        norm = max(math.hypot(vx, vy), 1e-12)
        score = (xy[:, 0] - cx) * (vx / norm) + (xy[:, 1] - cy) * (vy / norm)
        score[chosen] = -np.inf
        chosen.append(int(np.argmax(score)))
    return chosen


def rotate(vector: list[float] | tuple[float, float], angle: float) -> tuple[float, float]:
    """A vector turned by `angle` (counter-clockwise)."""
    c, s = detmath.cos(angle), detmath.sin(angle)
    return (c * vector[0] - s * vector[1], s * vector[0] + c * vector[1])


def in_body_frame(vector: np.ndarray, heading: float) -> tuple[float, float]:
    """A world-frame vector as robot with `heading` sees it: rotation by -heading."""
    x, y = float(vector[0]), float(vector[1])
    return rotate((x, y), -heading)
