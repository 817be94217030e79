"""The paper's control law as small pure functions, in robot i's body frame.

Body frame: x forward, y left, angles counter-clockwise, wrapped to (-pi, pi]. Vectors are
(x, y) tuples; plain floats keep an agent process small (no numpy needed for ~10 neighbours). sin, cos and
atan2 are runtime/detmath.py's, which give the same bits on every CPU (the C library's do not), and powers
are written as products (`**` on floats calls the C library's pow): a run is the same bits everywhere.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence

from swarmsplit.runtime.detmath import atan2, cos, sin

Vec = tuple[float, float]
HEADING: Vec = (1.0, 0.0)  # a_ic, the robot's current heading, in its own body frame


def wrap(angle: float) -> float:
    """Angle wrapped to (-pi, pi]."""
    a = math.fmod(angle + math.pi, 2.0 * math.pi)
    if a <= 0.0:
        a += 2.0 * math.pi
    return a - math.pi


def rotate(v: Vec, angle: float) -> Vec:
    c, s = cos(angle), sin(angle)
    return (c * v[0] - s * v[1], s * v[0] + c * v[1])


def normalize(v: Vec) -> Vec:
    """v / |v|, or (0, 0) for a zero vector."""
    n = math.hypot(v[0], v[1])
    if n < 1e-12:
        return (0.0, 0.0)
    return (v[0] / n, v[1] / n)


def relative_heading(bearing_ij: float, bearing_ji: float) -> float:
    # eq. 3: heading of j in i's frame from the two bearings, phi_ij = wrap(beta_ij - beta_ji + pi)
    return wrap(bearing_ij - bearing_ji + math.pi)


def turn_rate(dtheta: float, dt: float) -> float:
    # eq. 7: stimulus intensity c = |wrap(theta(t) - theta(t - dt))| / dt
    return abs(wrap(dtheta)) / dt


def select_leader(candidates: Iterable[tuple[int, float]], c_star: float) -> int | None:
    # eq. 8: l_i = argmax_j c_j over neighbours with c_j >= c* (a tie goes to the lower id)
    best, best_c = None, -math.inf
    for rid, c in candidates:
        if c < c_star:
            continue
        if c > best_c or (c == best_c and best is not None and rid < best):
            best, best_c = rid, c
    return best


def aligned_with(ranges: Sequence[float], near: float, at_least: int) -> list[int]:
    """The neighbours eq. 10 reads, as indices in their own order (docs/method.md, "A nearer alignment"): those
    whose range is at most `near`; where fewer than `at_least` are, the `at_least` nearest of any range (a tie goes
    to the earlier)."""
    within = [i for i, r in enumerate(ranges) if r <= near]
    if len(within) >= at_least:
        return within
    if len(ranges) <= at_least:
        return list(range(len(ranges)))
    return sorted(sorted(range(len(ranges)), key=lambda i: ranges[i])[:at_least])  # sorted() is stable


def alignment(relative_headings: Sequence[float]) -> Vec:
    # eq. 10: h_i = normalize(sum_j e^{i phi_ij})
    sx = sy = 0.0  # summed in order (Python 3.12's sum() of floats compensates, so its last bit differs)
    for p in relative_headings:
        sx += cos(p)
        sy += sin(p)
    return normalize((sx, sy))


def force_law(
    *, law: str, units: str, sigma_m: float, k_f: float, body_radius_m: float, min_gap_m: float
) -> Callable[[float], float]:
    """f(d) of eq. 12 (positive attracts, negative repels) as a function of the distance alone, its constant powers
    computed once (the position term calls it for every neighbour every tick)."""
    if law not in ("paper", "glj"):
        raise ValueError(f"force law {law!r}: expected 'paper' or 'glj'")
    s = 100.0 * sigma_m if units == "cm" else sigma_m
    s2 = s * s
    two_s4, s_far = 2.0 * s2 * s2, s2 * s2 if law == "paper" else s2
    contact, cm = 2.0 * body_radius_m, units == "cm"

    def f(distance: float) -> float:
        # eq. 12: f(d) = -k_f (2 s^4 / x^5 - s^2 / x^3) with x = d - 2r ("glj"; s^4 / x^3 as printed: "paper")
        x = max(distance - contact, min_gap_m)
        if cm:
            x = 100.0 * x
        x3 = x * x * x
        return -k_f * (two_s4 / (x3 * x * x) - s_far / x3)

    return f


def position_term(neighbours: Iterable[tuple[float, float]], force_of: Callable[[float], float]) -> Vec:
    # eq. 11: p_i = sum_j f(d_ij) e^{i beta_ij}, along the bearing of j (force_of: `force_law(...)`)
    px = py = 0.0
    for distance, bearing in neighbours:
        f = force_of(distance)
        px += f * cos(bearing)
        py += f * sin(bearing)
    return (px, py)


def pairing_term(leader_vector: Vec | None, term: str) -> Vec:
    # eq. 13: d_i = a_l - a_ic ("difference", as printed) or a_l ("follow"); 0 without a leader
    if leader_vector is None:
        return (0.0, 0.0)
    if term == "difference":
        return (leader_vector[0] - HEADING[0], leader_vector[1] - HEADING[1])
    if term == "follow":
        return leader_vector
    raise ValueError(f"pairing term {term!r}: expected 'difference' or 'follow'")


def stimulus_term(stimulus: Vec | None) -> Vec:
    # eq. 14: s_i = g_i a^e_i; g_i = 1 exactly when the board delivered a stimulus vector
    return (0.0, 0.0) if stimulus is None else stimulus


def control_vector(h: Vec, p: Vec, d: Vec, s: Vec, *, alpha: float, beta: float, gamma: float, eta: float) -> Vec:
    # eq. 9: a_i = normalize(alpha h + beta p + gamma d + eta s); keep the heading if all terms cancel
    ax = alpha * h[0] + beta * p[0] + gamma * d[0] + eta * s[0]
    ay = alpha * h[1] + beta * p[1] + gamma * d[1] + eta * s[1]
    a = normalize((ax, ay))
    return HEADING if a == (0.0, 0.0) else a


def smooth(a: Vec, previous: Vec, weight: float) -> Vec:
    """Moving average of the control vector: weight a + (1 - weight) previous, renormalized; `previous` is last
    tick's vector already turned into this tick's frame (motion.control_filter; 1: a as it is)."""
    if weight >= 1.0:
        return a
    m = normalize((weight * a[0] + (1.0 - weight) * previous[0], weight * a[1] + (1.0 - weight) * previous[1]))
    return HEADING if m == (0.0, 0.0) else m


def linear_speed(a: Vec, v_max: float) -> float:
    # eq. 15: v = (a_i . a_ic) v_max if a_i . a_ic >= 0 else 0
    dot = a[0] * HEADING[0] + a[1] * HEADING[1]
    return dot * v_max if dot >= 0.0 else 0.0


def angular_speed(a: Vec, k_w: float, w_max: float) -> float:
    # eq. 16: w = k_w * (angle from a_ic to a_i), turning towards a_i, clipped to w_max
    w = k_w * atan2(a[1], a[0])
    return max(-w_max, min(w_max, w))


def wheel_rpm(v: float, w: float, wheel_base_m: float, wheel_radius_m: float) -> tuple[float, float]:
    # eq. 17-18: v_L, v_R = (v -/+ w l / 2) * 60 / (2 pi r_w); counter-clockwise w speeds the right wheel
    k = 60.0 / (2.0 * math.pi * wheel_radius_m)
    return ((v - 0.5 * w * wheel_base_m) * k, (v + 0.5 * w * wheel_base_m) * k)
