"""The external stimulus: who senses it, when, and what their board delivers (eq. 14, 19-20)."""

from __future__ import annotations

import numpy as np


def edge_robots(xy: np.ndarray, vectors: np.ndarray) -> list[int]:
    """For each stimulus direction, the robot furthest along it from the centroid, distinct robots
    (docs/method.md, "Which robots sense the stimulus")."""
    rel = xy - xy.mean(axis=0)
    chosen: list[int] = []
    for vec in vectors:
        u = vec / max(float(np.linalg.norm(vec)), 1e-12)
        score = rel @ u
        score[chosen] = -np.inf
        chosen.append(int(np.argmax(score)))
    return chosen


def in_body_frame(vector: np.ndarray, heading: float) -> tuple[float, float]:
    """A world-frame vector as robot with `heading` sees it: rotation by -heading."""
    c, s = np.cos(heading), np.sin(heading)
    return (float(c * vector[0] + s * vector[1]), float(-s * vector[0] + c * vector[1]))
