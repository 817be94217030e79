"""The world's compiled kernels (numba): the loops over every pair of robots and every packet of a tick.

Only the world imports this module (robot processes never load numba, tests/unit/test_architecture.py). Each
kernel is the loop a numpy version would spread over dozens of array calls: at 10 robots those calls' own
overhead was most of a tick, at 1000 robots the temporaries were. Compiled once per machine and cached
(`cache=True`, beside this file).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

TWO_PI = 2.0 * math.pi
MIN_RANGING_GAIN = 0.25  # a receiver at the edge of its response gives no usable range (eq. 4)


@njit(cache=True, inline="always")
def _wrap(a: float) -> float:
    """An angle wrapped to (-pi, pi], the body frame's convention (by arithmetic, not trigonometry)."""
    return a - TWO_PI * math.ceil((a - math.pi) / TWO_PI)


@njit(cache=True)
def board_two(rx_pose, tx_xy, r, k_n, fov, z, bearing_sigma, power_sigma):  # pragma: no cover - compiled
    """Range and bearing of each packet by the analytic board (docs/method.md, "The range-and-bearing board
    model") when a receiver's response is one receiver spacing wide: only the two receivers either side of
    the source's bearing see it. z[:, 0] and z[:, 1] are those two receivers' power noise, z[:, 2] the
    bearing noise (standard normal draws)."""
    m = rx_pose.shape[0]
    out_range = np.empty(m)
    out_bearing = np.empty(m)
    step = TWO_PI / k_n
    cos_k, sin_k = np.cos(step * np.arange(k_n)), np.sin(step * np.arange(k_n))  # receiver axes, body frame
    for p in range(m):
        x, y, th = rx_pose[p, 0], rx_pose[p, 1], rx_pose[p, 2]
        dx, dy = x - tx_xy[p, 0], y - tx_xy[p, 1]
        d = max(math.sqrt(dx * dx + dy * dy), 1e-12)
        sx, sy = tx_xy[p, 0] + r * dx / d, tx_xy[p, 1] + r * dy / d  # the rim of the emitter facing me
        rel = (math.atan2(sy - y, sx - x) - th) % TWO_PI  # its bearing from my centre, body frame
        k_lo = int(rel / step) % k_n
        ct, st = math.cos(th), math.sin(th)
        mu = (0.0, 0.0)
        for c in range(2):
            k = (k_lo + c) % k_n
            ax, ay = ct * cos_k[k] - st * sin_k[k], st * cos_k[k] + ct * sin_k[k]  # the receiver's axis, world
            ux, uy = sx - (x + r * ax), sy - (y + r * ay)
            rho2 = max(ux * ux + uy * uy, 1e-12)
            # far-field response at the centre's bearing: a triangle of half-width fov about the axis
            gain = max(1.0 - abs(_wrap(rel - step * k)) / fov, 0.0)
            power = gain / rho2 * math.exp(power_sigma * z[p, c])
            mu = (power, mu[1]) if c == 0 else (mu[0], power)
        k_hi = (k_lo + 1) % k_n
        # the two strongest: by power, a tie to the lower receiver index
        hi_first = mu[1] > mu[0] or (mu[1] == mu[0] and k_hi < k_lo)
        k1, k2 = (k_hi, k_lo) if hi_first else (k_lo, k_hi)
        mu1, mu2 = (mu[1], mu[0]) if hi_first else (mu[0], mu[1])
        # eq. 2: xi = (phi1 mu1 + phi2 mu2) / (mu1 + mu2), interpolated on the circle (adjacent receivers)
        frac = mu2 / (mu1 + mu2) if mu1 + mu2 > 0.0 else 0.0
        phi1 = step * k1
        gap = -step if hi_first else step
        xi = _wrap(phi1 + frac * gap + bearing_sigma * z[p, 2])
        lam_sum, lam_n = 0.0, 0
        for k, mu_k in ((k1, mu1), (k2, mu2)):
            delta = abs(_wrap(xi - step * k))
            g = 1.0 - delta / fov
            if mu_k > 0.0 and g >= MIN_RANGING_GAIN:
                rho = math.sqrt(g / mu_k)  # distance from signal strength
                # eq. 4: lambda^2 - 2 r lambda cos|xi - phi_k| + (r^2 - rho^2) = 0, positive root
                sd = r * math.sin(delta)
                lam_sum += r * math.cos(delta) + math.sqrt(max(rho * rho - sd * sd, 0.0))
                lam_n += 1
        out_range[p] = lam_sum / lam_n + r if lam_n else np.nan  # eq. 5-6: the mean, d = lambda + r
        out_bearing[p] = xi
    return out_range, out_bearing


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
    its start, for up to `iterations` rounds; returns the new positions and every pair found in contact.
    Pairs are looked for among those within 2 min_d, found again once a body has moved min_d / 2 since: a
    pair further apart cannot have come into contact before then."""
    xy = xy.copy()
    n = xy.shape[0]
    ci, cj = close_pairs(xy, 2.0 * min_d)
    anchor = xy.copy()  # where the bodies were when the candidates were found
    found_i, found_j = np.empty(0, np.int64), np.empty(0, np.int64)
    touched = np.zeros(len(ci), np.bool_)
    for _ in range(iterations):
        moved = xy.copy()
        any_contact = False
        for p in range(len(ci)):
            a, b = ci[p], cj[p]
            dx, dy = xy[b, 0] - xy[a, 0], xy[b, 1] - xy[a, 1]
            if dx * dx + dy * dy >= min_d * min_d:
                continue
            any_contact = True
            touched[p] = True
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
            far = max(far, (xy[a, 0] - anchor[a, 0]) ** 2 + (xy[a, 1] - anchor[a, 1]) ** 2)
        if far > 0.25 * min_d * min_d:  # some body moved min_d / 2: look for the candidates again
            found_i, found_j = np.concatenate((found_i, ci[touched])), np.concatenate((found_j, cj[touched]))
            ci, cj = close_pairs(xy, 2.0 * min_d)
            touched = np.zeros(len(ci), np.bool_)
            anchor = xy.copy()
    return xy, np.concatenate((found_i, ci[touched])), np.concatenate((found_j, cj[touched]))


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
