"""The world's compiled kernels (numba): the loops over every pair of robots and every packet of a tick, and
every elementary function the world computes.

Only the world imports this module (robot processes never load numba, tests/unit/test_architecture.py). Each
kernel is the loop a numpy version would spread over dozens of array calls: at 10 robots those calls' own
overhead was most of a tick, at 1000 robots the temporaries were. Compiled once per machine and cached
(`cache=True`, beside this file).

Determinism (docs/architecture.md): sin, cos, atan2, exp and log are runtime/detmath.py's, called by their C
symbols (`_sin` ...), never numpy's or the C library's, which differ in the last bit from one CPU to another;
numba compiles without fast-math, so a * b + c stays two roundings and sums keep their order.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from swarmsplit.runtime.detmath_numba import atan2 as _atan2
from swarmsplit.runtime.detmath_numba import cos as _cos
from swarmsplit.runtime.detmath_numba import exp as _exp
from swarmsplit.runtime.detmath_numba import log as _log
from swarmsplit.runtime.detmath_numba import sin as _sin

TWO_PI = 2.0 * math.pi
MIN_RANGING_GAIN = 0.25  # a receiver at the edge of its response gives no usable range (eq. 4)


@njit(cache=True, inline="always")
def _wrap(a: float) -> float:
    """An angle wrapped to (-pi, pi], the body frame's convention (by arithmetic, not trigonometry)."""
    return a - TWO_PI * math.ceil((a - math.pi) / TWO_PI)


@njit(cache=True, inline="always")
def _source(rx_pose, tx_xy, p, r):
    """Receiver p's pose, the point of its emitter's rim that faces it, and that point's bearing from the
    receiver's centre in its body frame, in [0, 2 pi)."""
    x, y, th = rx_pose[p, 0], rx_pose[p, 1], rx_pose[p, 2]
    dx, dy = x - tx_xy[p, 0], y - tx_xy[p, 1]
    d = max(math.sqrt(dx * dx + dy * dy), 1e-12)
    sx, sy = tx_xy[p, 0] + r * dx / d, tx_xy[p, 1] + r * dy / d
    return x, y, th, sx, sy, (_atan2(sy - y, sx - x) - th) % TWO_PI


@njit(cache=True, inline="always")
def _power(x, y, ct, st, ck, sk, sx, sy, r, rel, axis, fov, noise):
    """Noise-free power on the receiver whose axis is at body angle `axis` (cos ck, sin sk), times `noise`:
    1 / rho^2 of the distance from the receiver to the source, times the far-field response, a triangle of
    half-width fov about the axis at the source's bearing from the centre (docs/method.md)."""
    ax, ay = ct * ck - st * sk, st * ck + ct * sk  # the receiver's axis, world frame
    ux, uy = sx - (x + r * ax), sy - (y + r * ay)
    rho2 = max(ux * ux + uy * uy, 1e-12)
    gain = max(1.0 - abs(_wrap(rel - axis)) / fov, 0.0)
    return gain / rho2 * noise


@njit(cache=True, inline="always")
def _decode(k1, k2, mu1, mu2, step, fov, r, bearing_noise):
    """Eq. 2 and 4-6 from the two strongest receivers k1, k2 (powers mu1 >= mu2): the board's bearing and range."""
    # eq. 2: xi = (phi1 mu1 + phi2 mu2) / (mu1 + mu2), interpolated on the circle
    frac = mu2 / (mu1 + mu2) if mu1 + mu2 > 0.0 else 0.0
    xi = _wrap(step * k1 + frac * _wrap(step * k2 - step * k1) + bearing_noise)
    lam_sum, lam_n = 0.0, 0
    for c in range(2):
        k, mu_k = (k1, mu1) if c == 0 else (k2, mu2)
        delta = abs(_wrap(xi - step * k))
        g = 1.0 - delta / fov
        if mu_k > 0.0 and g >= MIN_RANGING_GAIN:
            rho = math.sqrt(g / mu_k)  # distance from signal strength
            # eq. 4: lambda^2 - 2 r lambda cos|xi - phi_k| + (r^2 - rho^2) = 0, positive root
            sd = r * _sin(delta)
            lam_sum += r * _cos(delta) + math.sqrt(max(rho * rho - sd * sd, 0.0))
            lam_n += 1
    return (lam_sum / lam_n + r if lam_n else np.nan), xi  # eq. 5-6: the mean, d = lambda + r


@njit(cache=True)
def _axes(k_n):  # pragma: no cover - compiled
    step = TWO_PI / k_n
    cos_k, sin_k = np.empty(k_n), np.empty(k_n)
    for k in range(k_n):
        cos_k[k], sin_k[k] = _cos(step * k), _sin(step * k)
    return step, cos_k, sin_k


@njit(cache=True)
def board_two(rx_pose, tx_xy, r, k_n, fov, z, bearing_sigma, power_sigma):  # pragma: no cover - compiled
    """Range and bearing of each packet by the analytic board (docs/method.md, "The range-and-bearing board
    model") when a receiver's response is one receiver spacing wide: only the two receivers either side of
    the source's bearing see it. z[:, 0] and z[:, 1] are those two receivers' power noise, z[:, 2] the
    bearing noise (standard normal draws). Noise-free, the same numbers as `board_general`."""
    m = rx_pose.shape[0]
    out_range, out_bearing = np.empty(m), np.empty(m)
    step, cos_k, sin_k = _axes(k_n)
    for p in range(m):
        x, y, th, sx, sy, rel = _source(rx_pose, tx_xy, p, r)
        k_lo = int(rel / step) % k_n
        k_hi = (k_lo + 1) % k_n
        ct, st = _cos(th), _sin(th)
        mu_lo = _power(
            x, y, ct, st, cos_k[k_lo], sin_k[k_lo], sx, sy, r, rel, step * k_lo, fov, _exp(power_sigma * z[p, 0])
        )
        mu_hi = _power(
            x, y, ct, st, cos_k[k_hi], sin_k[k_hi], sx, sy, r, rel, step * k_hi, fov, _exp(power_sigma * z[p, 1])
        )
        # the two strongest: by power, a tie to the lower receiver index
        if mu_hi > mu_lo or (mu_hi == mu_lo and k_hi < k_lo):
            out_range[p], out_bearing[p] = _decode(k_hi, k_lo, mu_hi, mu_lo, step, fov, r, bearing_sigma * z[p, 2])
        else:
            out_range[p], out_bearing[p] = _decode(k_lo, k_hi, mu_lo, mu_hi, step, fov, r, bearing_sigma * z[p, 2])
    return out_range, out_bearing


@njit(cache=True)
def board_general(rx_pose, tx_xy, r, k_n, fov, z_power, z_bearing, bearing_sigma, power_sigma):  # pragma: no cover
    """Range and bearing of each packet by the analytic board with any number of receivers and any response
    width: every receiver's power (z_power[p, k] its noise), the two strongest (a tie to the lower index),
    eq. 2 and 4-6 (z_bearing[p] the bearing noise)."""
    m = rx_pose.shape[0]
    out_range, out_bearing = np.empty(m), np.empty(m)
    step, cos_k, sin_k = _axes(k_n)
    for p in range(m):
        x, y, th, sx, sy, rel = _source(rx_pose, tx_xy, p, r)
        ct, st = _cos(th), _sin(th)
        k1, k2, mu1, mu2 = -1, -1, -1.0, -1.0
        for k in range(k_n):
            noise = _exp(power_sigma * z_power[p, k])
            mu = _power(x, y, ct, st, cos_k[k], sin_k[k], sx, sy, r, rel, step * k, fov, noise)
            if mu > mu1:
                k2, mu2, k1, mu1 = k1, mu1, k, mu
            elif mu > mu2:
                k2, mu2 = k, mu
        out_range[p], out_bearing[p] = _decode(k1, k2, mu1, mu2, step, fov, r, bearing_sigma * z_bearing[p])
    return out_range, out_bearing


@njit(cache=True)
def integrate_unicycle(pose, v, w, dt):  # pragma: no cover - compiled
    """Eq. 1 integrated exactly over dt for constant (v, w) per robot; headings wrapped to (-pi, pi]."""
    n = pose.shape[0]
    out = np.empty_like(pose)
    for i in range(n):
        x, y, th = pose[i, 0], pose[i, 1], pose[i, 2]
        dth = w[i] * dt
        if abs(dth) < 1e-9:  # a straight line: the arc's limit
            dx, dy = v[i] * dt * _cos(th + 0.5 * dth), v[i] * dt * _sin(th + 0.5 * dth)
        else:
            dx = v[i] / w[i] * (_sin(th + dth) - _sin(th))
            dy = -v[i] / w[i] * (_cos(th + dth) - _cos(th))
        out[i, 0], out[i, 1], out[i, 2] = x + dx, y + dy, _wrap(th + dth)
    return out


@njit(cache=True, inline="always")
def _interp(x, xp, fp):
    """fp at x on the line through the two points of xp (increasing) around it; beyond the first or the last
    point, the end segment's line extended: the interpolation the real board's plugin calls, in its form
    (docs/robustness.md, "The real E-puck")."""
    last = len(xp) - 1
    j = min(max(np.searchsorted(xp, x, side="left") - 1, 0), last - 1)
    x0, y0, x1, y1 = xp[j], fp[j], xp[j + 1], fp[j + 1]
    return (x * (y0 - y1)) / (x0 - x1) + (-x1 * y0 + x0 * y1) / (x0 - x1)


@njit(cache=True)
def real_board_gaps(gap_cm, table_gap, table_mu, table_sigma, z, cal_a, cal_b):  # pragma: no cover - compiled
    """The real board's measured gaps (cm) for true gaps: a lognormal power exp(mu + sigma z) with mu and sigma
    interpolated in the table at the true gap, turned back by the calibration curve gap = exp(a + b P)."""
    out = np.empty(len(gap_cm))
    for p in range(len(gap_cm)):
        mu = _interp(gap_cm[p], table_gap, table_mu)
        sigma = _interp(gap_cm[p], table_gap, table_sigma)
        out[p] = _exp(cal_a + cal_b * _exp(mu + sigma * z[p]))
    return out


@njit(cache=True)
def box_muller(u):  # pragma: no cover - compiled
    """Standard normals from uniforms in [0, 1), two from each pair: sqrt(-2 log(1 - u0)) (cos, sin)(2 pi u1)."""
    out = np.empty(len(u))
    for q in range(len(u) // 2):
        radius = math.sqrt(-2.0 * _log(1.0 - u[2 * q]))
        angle = TWO_PI * u[2 * q + 1]
        out[2 * q], out[2 * q + 1] = radius * _cos(angle), radius * _sin(angle)
    return out


@njit(cache=True)
def neg_log_1m(u):  # pragma: no cover - compiled
    """-log(1 - u) of uniforms in [0, 1): unit exponential draws."""
    out = np.empty(len(u))
    for q in range(len(u)):
        out[q] = -_log(1.0 - u[q])
    return out


@njit(cache=True)
def partial_shuffle(n, k, u):  # pragma: no cover - compiled
    """k distinct indices of range(n), increasing, from k uniforms: the first k places of a Fisher-Yates shuffle."""
    idx = np.arange(n)
    for q in range(k):
        j = min(q + int(u[q] * (n - q)), n - 1)
        idx[q], idx[j] = idx[j], idx[q]
    return np.sort(idx[:k])


@njit(cache=True)
def power_of_ratio(d, scale, k):  # pragma: no cover - compiled
    """(d / scale)^k for k > 0, elementwise: exp(k log(d / scale)), 0 at d = 0."""
    out = np.empty(len(d))
    for q in range(len(d)):
        x = d[q] / scale
        out[q] = _exp(k * _log(x)) if x > 0.0 else 0.0
    return out


@njit(cache=True)
def heading_sums(theta, members):  # pragma: no cover - compiled
    """sum cos(theta) and sum sin(theta) over the robots `members`, in their order."""
    sc, ss = 0.0, 0.0
    for q in range(len(members)):
        sc += _cos(theta[members[q]])
        ss += _sin(theta[members[q]])
    return sc, ss


@njit(cache=True)
def close_pairs(xy, radius):  # pragma: no cover - compiled
    """Index pairs (i < j) of points closer than `radius`, by a uniform grid of cells `radius` wide: each point
    looks only at the points of its own and the 8 cells around it (cost grows with the neighbours, not n^2)."""
    n = xy.shape[0]
    if n < 2:
        return np.empty(0, np.int64), np.empty(0, np.int64)
    r2 = radius * radius
    cx = np.floor(xy[:, 0] / radius).astype(np.int64)
    cy = np.floor(xy[:, 1] / radius).astype(np.int64)
    cx -= cx.min() - 1  # one empty row and column of cells on every side
    cy -= cy.min() - 1
    width = cy.max() + 2
    cells = (cx.max() + 2) * width
    key = cx * width + cy
    if cells <= 16 * n + 65536:  # a compact grid: each cell's points by a counting sort
        start = np.zeros(cells + 1, np.int64)
        for a in range(n):
            start[key[a] + 1] += 1
        for c in range(cells):
            start[c + 1] += start[c]
        fill = start[:-1].copy()
        order = np.empty(n, np.int64)
        for a in range(n):
            order[fill[key[a]]] = a
            fill[key[a]] += 1
    else:  # points spread far apart: sorted keys, each cell found by a binary search
        order = np.argsort(key, kind="mergesort")
        start = np.empty(0, np.int64)
    skey = key[order]
    cap = max(64, 8 * n)
    out_i, out_j = np.empty(cap, np.int64), np.empty(cap, np.int64)
    at = 0
    # each pair once: a's own cell (b > a) and the four cells after it (every b there), never the four before
    stencil = ((0, 0), (0, 1), (1, -1), (1, 0), (1, 1))
    for a in range(n):
        ax, ay = xy[a, 0], xy[a, 1]
        for ox, oy in stencil:
            target = key[a] + ox * width + oy
            if len(start):
                lo, hi = start[target], start[target + 1]
            else:
                lo = np.searchsorted(skey, target, side="left")
                hi = np.searchsorted(skey, target, side="right")
            for s in range(lo, hi):
                b = order[s]
                if ox == 0 and oy == 0 and b <= a:
                    continue
                dx, dy = ax - xy[b, 0], ay - xy[b, 1]
                if dx * dx + dy * dy < r2:
                    if at == cap:  # more pairs than room: twice the room
                        cap *= 2
                        grown_i, grown_j = np.empty(cap, np.int64), np.empty(cap, np.int64)
                        grown_i[:at], grown_j[:at] = out_i[:at], out_j[:at]
                        out_i, out_j = grown_i, grown_j
                    out_i[at], out_j[at] = min(a, b), max(a, b)
                    at += 1
    return out_i[:at].copy(), out_j[:at].copy()


@njit(cache=True)
def resolve_contacts(xy, min_d, iterations):  # pragma: no cover - compiled
    """Overlapping bodies pushed apart symmetrically, half each, every pair of a round from the positions at
    its start, for up to `iterations` rounds; returns the new positions. Pairs are looked for among those
    within 2 min_d, found again once a body has moved min_d / 2 since: a pair further apart cannot have come
    into contact before then."""
    xy = xy.copy()
    n = xy.shape[0]
    ci, cj = close_pairs(xy, 2.0 * min_d)
    anchor = xy.copy()  # where the bodies were when the candidates were found
    for _ in range(iterations):
        moved = xy.copy()
        any_contact = False
        for p in range(len(ci)):
            a, b = ci[p], cj[p]
            dx, dy = xy[b, 0] - xy[a, 0], xy[b, 1] - xy[a, 1]
            if dx * dx + dy * dy >= min_d * min_d:
                continue
            any_contact = True
            dist = math.sqrt(dx * dx + dy * dy)
            nx, ny = (dx / dist, dy / dist) if dist > 1e-12 else (1.0, 0.0)
            push = 0.5 * (min_d - dist + 1e-9)
            moved[a, 0] -= push * nx
            moved[a, 1] -= push * ny
            moved[b, 0] += push * nx
            moved[b, 1] += push * ny
        if not any_contact:
            break
        xy = moved
        far = 0.0
        for a in range(n):
            ex, ey = xy[a, 0] - anchor[a, 0], xy[a, 1] - anchor[a, 1]
            far = max(far, ex * ex + ey * ey)
        if far > 0.25 * min_d * min_d:  # some body moved min_d / 2: look for the candidates again
            ci, cj = close_pairs(xy, 2.0 * min_d)
            anchor = xy.copy()
    return xy


@njit(cache=True)
def component_labels(n, i, j):  # pragma: no cover - compiled
    """Each of the n nodes labelled with the smallest id of its connected component (edges i[k] - j[k])."""
    parent = np.arange(n)
    for k in range(len(i)):
        a, b = i[k], j[k]
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        while parent[b] != b:
            parent[b] = parent[parent[b]]
            b = parent[b]
        if a < b:
            parent[b] = a
        elif b < a:
            parent[a] = b
    for a in range(n):  # the root of each tree is its smallest id: unions always hang the larger root below
        root = a
        while parent[root] != root:
            root = parent[root]
        parent[a] = root
    return parent
