"""The paper's controller for every robot of an in-process run at once: the study's fast path.

The controller's arithmetic in a second form, beside its first (agents/controller.py and the stages it runs:
agents/perception.py, agents/pairing.py, agents/control_math.py, which stay the one definition of what a robot
does): every robot's step of a tick in one compiled loop over the tick's packet arrays (bus_schema/rx_batch.py),
instead of a Python object per packet and per robot. It takes from the controller's own definitions what it must
agree on: the preset, as one record whose fields are the preset's by name (`config_record`, generated from
agents/config.py: a new preset field is there for the kernel to read, `cfg.section_field`), and the constants of
the stages (agents/pairing.py, agents/perception.py). It computes the same thing operation by operation, in the
same order, with the same elementary functions (runtime/detmath_numba.py: detmath's C symbols; CPython's correctly
rounded hypot written out), so that it answers bit for bit what the robots' own controllers answer:
tests/unit/test_batched.py steps both on the same worlds, every preset and the flocking baseline on every channel,
and compares every Tx, and the fingerprints run both ways.

A run takes this path when its transport is `inproc`, its controller is the paper's (`pairing`) or the flocking
baseline, and nothing asks the robots for their View (the recording's robots' view); otherwise the robots' own
controllers run (`BatchedControllers.supports` says why not, and the run's summary says which ran). Robot processes
never load this module (it loads numpy and numba). docs/performance.md has what it gains.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from typing import Any

import numpy as np
from numba import njit

from swarmsplit.agents.config import ControllerConfig
from swarmsplit.agents.pairing import ANNOUNCED_C, ANNOUNCEMENT, MAX_RECRUIT
from swarmsplit.agents.perception import HEADING_HISTORY_TICKS
from swarmsplit.bus_schema.rx_batch import PayloadTable, TxBatch, ViewColumns
from swarmsplit.runtime.detmath_numba import atan2 as _atan2
from swarmsplit.runtime.detmath_numba import cos as _cos
from swarmsplit.runtime.detmath_numba import exp as _exp
from swarmsplit.runtime.detmath_numba import log as _log
from swarmsplit.runtime.detmath_numba import sin as _sin

PI = math.pi
TWO_PI = 2.0 * math.pi
NONE = -1  # no leader, no partner


# --------------------------------------------------------------- the preset, by field name

SECTIONS = ("weights", "force", "pairing", "motion", "perception")  # ControllerConfig's tables


def _kind(hint: Any) -> Any:
    """The record's type of a preset field: its numpy scalar, or for a reading (a Literal of names) its index."""
    if typing.get_origin(hint) is typing.Literal:
        return np.int64
    return {bool: np.bool_, int: np.int64, float: np.float64}[hint]


def _section_fields() -> list[tuple[str, str, Any]]:
    """(section, field, type hint) of every preset field the controller reads, in the preset's order."""
    hints = typing.get_type_hints(ControllerConfig)
    out = []
    for section in SECTIONS:
        cls = hints[section]
        out += [(section, f.name, typing.get_type_hints(cls)[f.name]) for f in dataclasses.fields(cls)]
    return out


FIELDS = _section_fields()
RECORD = np.dtype([(f"{sec}_{name}", _kind(hint)) for sec, name, hint in FIELDS], align=True)
# each reading's choices (a Literal's names), so that the kernel compares a field with a reading by its name
CHOICES = {
    f"{sec}_{name}": typing.get_args(hint) for sec, name, hint in FIELDS if typing.get_origin(hint) is typing.Literal
}


def reading(field: str, name: str) -> int:
    """The index a reading's name has in its field of the record (`reading("pairing_term", "follow")`)."""
    return CHOICES[field].index(name)


def config_record(config: ControllerConfig) -> np.ndarray:
    """The preset as the kernel reads it: an array of one record, a field per preset field (`cfg.motion_k_w`)."""
    rec = np.zeros(1, dtype=RECORD)
    for sec, name, _ in FIELDS:
        value = getattr(getattr(config, sec), name)
        key = f"{sec}_{name}"
        rec[0][key] = CHOICES[key].index(value) if key in CHOICES else value
    return rec


SOURCE_RELATIVE = reading("pairing_intensity_source", "relative")
SCORE_OVER_RANGE = reading("pairing_score", "intensity_over_range")
TERM_FOLLOW = reading("pairing_term", "follow")
DIRECTION_BEARING = reading("force_direction", "bearing")
UNITS_CM = reading("force_units", "cm")
LAW_PAPER = reading("force_law", "paper")
SPLIT = 134217729.0  # 2^27 + 1: Dekker's split of a double into two halves


# --------------------------------------------------------------- control_math, as agents/control_math.py has it


@njit(cache=True, inline="always")
def _max(a, b):  # Python's max(a, b): the first unless the second is greater (signed zeros as Python keeps them)
    return b if b > a else a


@njit(cache=True, inline="always")
def _min(a, b):  # Python's min(a, b)
    return b if b < a else a


@njit(cache=True, inline="always")
def _wrap(angle):
    a = np.fmod(angle + PI, TWO_PI)  # exact, as math.fmod (numba has no math.fmod)
    if a <= 0.0:
        a += TWO_PI
    return a - PI


@njit(cache=True, inline="always")
def _two_prod(a, b):
    """a * b = p + e exactly (Dekker): the pair CPython's hypot takes from fma."""
    p = a * b
    t = SPLIT * a
    ah = t - (t - a)
    al = a - ah
    t = SPLIT * b
    bh = t - (t - b)
    bl = b - bh
    return p, ((ah * bh - p) + ah * bl + al * bh) + al * bl


@njit(cache=True)
def _hypot(x, y):
    """math.hypot(x, y) as CPython computes it (Modules/mathmodule.c: vector_norm), to the last bit."""
    x, y = abs(x), abs(y)
    if math.isinf(x) or math.isinf(y):
        return math.inf
    if math.isnan(x) or math.isnan(y):
        return math.nan
    mx = y if y > x else x
    if mx == 0.0:
        return mx
    _m, e = math.frexp(mx)
    if e < -1023:  # subnormal: as CPython, scaled into the normals first
        return 2.2250738585072014e-308 * _hypot(x / 2.2250738585072014e-308, y / 2.2250738585072014e-308)
    scale = math.ldexp(1.0, -e)
    csum, frac1, frac2 = 1.0, 0.0, 0.0
    for v in (x, y):
        hi, lo = _two_prod(v * scale, v * scale)
        s = csum + hi
        frac2 += (csum - s) + hi
        csum = s
        frac1 += lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2))
    hi, lo = _two_prod(-h, h)
    s = csum + hi
    frac2 += (csum - s) + hi
    csum = s
    frac1 += lo
    h += (csum - 1.0 + (frac1 + frac2)) / (2.0 * h)
    return h / scale


@njit(cache=True, inline="always")
def _normalize(x, y):
    n = _hypot(x, y)
    if n < 1e-12:
        return 0.0, 0.0
    return x / n, y / n


@njit(cache=True, inline="always")
def _aligns(j, tick, recent, near, si, me, seen_slot, seen_range, seen_phi):
    """Does eq. 10 read my neighbour j (controller.py: _terms): heard lately, this near, with a heading."""
    return not (tick - si[me, seen_slot[j], I_ARRIVED] > recent or seen_range[j] > near or math.isnan(seen_phi[j]))


@njit(cache=True, inline="always")
def _rotate(x, y, angle):
    c, s = _cos(angle), _sin(angle)
    return c * x - s * y, s * x + c * y


@njit(cache=True, inline="always")
def _angular_speed(ax, ay, k_w, w_max):  # eq. 16
    return _max(-w_max, _min(w_max, k_w * _atan2(ay, ax)))


@njit(cache=True, inline="always")
def _force(distance, contact, min_gap, cm, k_f, two_s4, s_far):  # eq. 12, as control_math.force_law binds it
    x = _max(distance - contact, min_gap)
    if cm:
        x = 100.0 * x
    x3 = x * x * x
    return -k_f * (two_s4 / (x3 * x * x) - s_far / x3)


@njit(cache=True, inline="always")
def _relative_intensity(ht, hp, n, dt):  # eq. 7 on eq. 3's relative heading, over the kept history
    if n < 2 or ht[n - 1] == ht[0]:
        return 0.0
    return abs(_wrap(hp[n - 1] - hp[0])) / ((ht[n - 1] - ht[0]) * dt)


@njit(cache=True, inline="always")
def _keep_and_intensity(ht, hp, pair_i, t, phi, wticks, by_time, dt):
    """Keep the sample (t, phi) of eq. 3's relative heading in a neighbour's history and give eq. 7's intensity
    over it (perception.py: _tracked keeps a sample every tick and drops those older than the window; _seen keeps
    one per packet, a repeat skipped, and the last window + 1)."""
    k = pair_i[I_HISTN]
    if by_time or k == 0 or ht[k - 1] != t:
        ht[k], hp[k] = t, phi
        k += 1
        drop = 0
        if by_time:
            while ht[drop] < t - wticks:
                drop += 1
        elif k > wticks + 1:
            drop = k - (wticks + 1)
        if drop:
            for q in range(k - drop):
                ht[q], hp[q] = ht[q + drop], hp[q + drop]
            k -= drop
        pair_i[I_HISTN] = k
    return _relative_intensity(ht, hp, k, dt)


@njit(cache=True, inline="always")
def _quantile(values, n, buf, quantile):
    """The quantile of values[:n] (perception.py: _quantile), sorted by insertion into `buf`."""
    for q in range(n):
        v, r = values[q], q
        while r > 0 and buf[r - 1] > v:
            buf[r] = buf[r - 1]
            r -= 1
        buf[r] = v
    if quantile == 0.5:
        return buf[n // 2] if n % 2 else 0.5 * (buf[n // 2 - 1] + buf[n // 2])
    pos = quantile * (n - 1)
    i = int(pos)
    if i >= n - 1:
        return buf[n - 1]
    return buf[i] + (pos - i) * (buf[i + 1] - buf[i])


# --------------------------------------------------------------- one tick of every robot


# each robot's state, packed so that a call passes a few arrays (numba unpacks every argument on every call):
# per robot i and slot j of its neighbour table (agents/perception.py's entries, in the order they were first heard;
# order[i, j] the neighbour's id): floats fs[i, j, F_*] and ints si[i, j, I_*]; the slots grow as the table needs
F_BEARING, F_C, F_AX, F_AY, F_BJI, F_RANGE, F_PHI, F_TURN, F_FIELDS = range(9)
I_TICK, I_PARTNER, I_ARRIVED, I_MEASURED, I_LOGN, I_HISTN, I_PHITICK, I_FIELDS = range(8)
# per robot: floats rf[i, R_*] and ints ri[i, RI_*] (the pairing choice, the announcement, the control filter)
R_HEADING, R_SINCE, R_RECRUIT, R_APX, R_APY, R_LAST_OK, R_FIELDS = range(7)
RI_LEADER, RI_CNT, RI_HASPREV, RI_FIELDS = range(4)
# per packet of the tick: floats pf[p, P_*] (range, bearing and what its payload says)
P_RANGE, P_BEARING, P_C, P_AX, P_AY, P_BJI, P_FIELDS = range(7)
# the outputs of robot i: floats out[i, O_*]
O_WL, O_WR, O_C, O_W, O_AX, O_AY, O_FIELDS = range(7)
V_FIELDS = 12  # a View's numbers: c_own, c_sent and the ten of its terms


@njit(cache=True)
def step_all(
    tick,
    t,
    dt,
    offsets,
    senders,
    pk_ticks,
    ages,
    partners,
    pf,
    odometry,
    stimulus,
    has_stim,
    config,
    platform,
    pairs,
    fs,
    si,
    rf,
    ri,
    order,
    log_t,
    log_v,
    hist_t,
    hist_p,
    hd_tick,
    hd_val,
    out,
    out_partner,
    views,
    view_f,
    view_lead,
    view_m,
    view_nb,
):
    """Every robot's step of tick `tick` (agents/controller.py: PairingController.step), from its packets
    (rows offsets[i]:offsets[i + 1]), odometry and stimulus; its wheel command and broadcast into out. `config`
    is the preset as an array of one record (config_record); `platform` the robot's wheel base, wheel radius and
    body radius, as the Rx says them; `pairs`: the paper's pairing (False: the flocking baseline). With `views`,
    what each perceived and decided (controller.py: view) into view_f (c_own, c_sent, then h, p, d, s and a),
    view_lead, view_m (its neighbours' count) and view_nb (each neighbour's id, range, bearing, c and phi)."""
    cfg = config[0]
    relative = cfg.pairing_intensity_source == SOURCE_RELATIVE
    track, rwin = cfg.perception_track_headings, cfg.perception_range_window_ticks
    rquantile = cfg.perception_range_quantile
    extrapolate = cfg.perception_extrapolate_turn
    wticks, memory = cfg.pairing_relative_window_ticks, cfg.perception_neighbor_memory_ticks
    recent = cfg.perception_flock_memory_ticks  # controller.py: _terms reads only these for eq. 10-12
    avoid_mutual, by_range = cfg.pairing_avoid_mutual, cfg.pairing_score == SCORE_OVER_RANGE
    stim_leads, announce = cfg.pairing_stimulated_leads, cfg.pairing_announce_stimulus
    recruit_factor = cfg.pairing_announce_recruit
    recruit_on = recruit_factor > 1.0
    follow, bearing_dir = cfg.pairing_term == TERM_FOLLOW, cfg.force_direction == DIRECTION_BEARING
    cm = cfg.force_units == UNITS_CM
    k_w, w_max, c_star, sticky_s = cfg.motion_k_w, cfg.motion_w_max, cfg.pairing_c_star, cfg.pairing_sticky_s
    hold_after = cfg.pairing_hold_after_s
    alpha, beta, gamma, eta = cfg.weights_alpha, cfg.weights_beta, cfg.weights_gamma, cfg.weights_eta
    alpha_led = alpha * cfg.weights_follower_alignment  # controller.py: step (x 1.0 is exact: off)
    near = cfg.weights_alignment_m  # controller.py: _terms, eq. 10 over the neighbours this near
    at_least = cfg.weights_alignment_at_least  # with fewer within it, this many, the nearest (0: off)
    control_filter, v_max = cfg.motion_control_filter, cfg.motion_v_max
    min_gap, k_f, radius = cfg.force_min_gap_m, cfg.force_k_f, cfg.perception_neighborhood_m
    wheel_base, wheel_radius, contact = platform[0], platform[1], 2.0 * platform[2]
    # eq. 12's constants, as control_math.force_law binds them
    s_law = 100.0 * cfg.force_sigma_m if cm else cfg.force_sigma_m
    s2 = s_law * s_law
    two_s4, s_far = 2.0 * s2 * s2, s2 * s2 if cfg.force_law == LAW_PAPER else s2
    n = offsets.shape[0] - 1
    cap = order.shape[1]
    buf = np.empty(max(1, log_v.shape[2]))
    seen_id = np.empty(cap, np.int64)
    seen_slot = np.empty(cap, np.int64)  # where each neighbour's state is, in my table
    seen_range = np.empty(cap)
    seen_bearing = np.empty(cap)
    seen_phi = np.empty(cap)
    seen_c = np.empty(cap)
    fresh = np.zeros(cap, np.bool_)
    for me in range(n):
        dtheta = odometry[me, 1]
        # ---------------------------------------------------------- perceive (agents/perception.py: update)
        if track:
            rf[me, R_HEADING] += dtheta
            hs = tick % HEADING_HISTORY_TICKS
            hd_tick[me, hs], hd_val[me, hs] = tick, rf[me, R_HEADING]
        for j in range(ri[me, RI_CNT]):
            fresh[j] = False
        # my table: a slot per neighbour, in the order they were first heard (order[me, slot] its id)
        for p in range(offsets[me], offsets[me + 1]):
            s = senders[p]
            if s == me:
                continue
            sl = -1
            for j in range(ri[me, RI_CNT]):
                if order[me, j] == s:
                    sl = j
                    break
            if sl < 0:
                sl = ri[me, RI_CNT]
                order[me, sl] = s
                ri[me, RI_CNT] += 1
                si[me, sl, I_LOGN], si[me, sl, I_HISTN] = 0, 0
                fs[me, sl, F_PHI], si[me, sl, I_PHITICK], fs[me, sl, F_RANGE], fs[me, sl, F_TURN] = (
                    math.nan,
                    -1,
                    0.0,
                    0.0,
                )
            elif not pk_ticks[p] > si[me, sl, I_TICK]:
                continue  # a late packet older than the one kept is ignored
            si[me, sl, I_TICK], fs[me, sl, F_BEARING] = pk_ticks[p], pf[p, P_BEARING]
            fs[me, sl, F_C], fs[me, sl, F_AX], fs[me, sl, F_AY] = pf[p, P_C], pf[p, P_AX], pf[p, P_AY]
            si[me, sl, I_PARTNER], fs[me, sl, F_BJI] = partners[p], pf[p, P_BJI]
            si[me, sl, I_ARRIVED], si[me, sl, I_MEASURED] = tick, tick - ages[p]
            fresh[sl] = True
            if rwin > 1:
                k = si[me, sl, I_LOGN]
                log_t[me, sl, k], log_v[me, sl, k] = pk_ticks[p], _log(_max(pf[p, P_RANGE], 1e-6))
                k += 1
                oldest = pk_ticks[p] - rwin
                drop = 0
                while log_t[me, sl, drop] <= oldest:
                    drop += 1
                if drop:
                    for q in range(k - drop):
                        log_t[me, sl, q], log_v[me, sl, q] = log_t[me, sl, q + drop], log_v[me, sl, q + drop]
                    k -= drop
                si[me, sl, I_LOGN] = k
                fs[me, sl, F_RANGE] = _exp(_quantile(log_v[me, sl], k, buf, rquantile))
            else:
                fs[me, sl, F_RANGE] = pf[p, P_RANGE]
            if track and extrapolate:  # perception.py: read only to carry its heading (else it stays 0)
                fs[me, sl, F_TURN] = _angular_speed(pf[p, P_AX], pf[p, P_AY], k_w, w_max)
        # forget neighbours not heard for `memory` ticks, keeping the others' order (their slots moved up)
        kept = 0
        for j in range(ri[me, RI_CNT]):
            if tick - si[me, j, I_ARRIVED] > memory:
                continue
            if kept != j:
                order[me, kept], fresh[kept] = order[me, j], fresh[j]
                fs[me, kept], si[me, kept] = fs[me, j], si[me, j]
                log_t[me, kept], log_v[me, kept] = log_t[me, j], log_v[me, j]
                hist_t[me, kept], hist_p[me, kept] = hist_t[me, j], hist_p[me, j]
            kept += 1
        ri[me, RI_CNT] = kept
        m = ri[me, RI_CNT]
        for j in range(m):
            s = order[me, j]
            seen_id[j], seen_slot[j] = s, j
            seen_range[j] = fs[me, j, F_RANGE]
            if track:  # perception.py: _tracked
                h_now = rf[me, R_HEADING]
                mt = si[me, j, I_MEASURED]
                hs = mt % HEADING_HISTORY_TICKS
                turned = h_now - (hd_val[me, hs] if hd_tick[me, hs] == mt else h_now)
                seen_bearing[j] = _wrap(fs[me, j, F_BEARING] - turned)
                w_j = fs[me, j, F_TURN]
                bji = fs[me, j, F_BJI] if fresh[j] else math.nan
                if not math.isnan(bji):
                    age = tick - mt
                    fs[me, j, F_PHI] = _wrap(_wrap(fs[me, j, F_BEARING] - bji + PI) - turned + w_j * age * dt)
                    si[me, j, I_PHITICK] = tick
                elif not math.isnan(fs[me, j, F_PHI]) and si[me, j, I_PHITICK] < tick:
                    pt = si[me, j, I_PHITICK]
                    hs = pt % HEADING_HISTORY_TICKS
                    mine = h_now - (hd_val[me, hs] if hd_tick[me, hs] == pt else h_now)
                    fs[me, j, F_PHI] = _wrap(fs[me, j, F_PHI] - mine + w_j * (tick - pt) * dt)
                    si[me, j, I_PHITICK] = tick
                phi = fs[me, j, F_PHI]
            else:  # perception.py: _seen
                seen_bearing[j] = fs[me, j, F_BEARING]
                bji = fs[me, j, F_BJI]
                phi = math.nan if math.isnan(bji) else _wrap(fs[me, j, F_BEARING] - bji + PI)  # eq. 3
            seen_phi[j] = phi
            if not relative:
                seen_c[j] = fs[me, j, F_C]
            elif math.isnan(phi):
                seen_c[j] = 0.0
            else:  # tracked: a sample every tick, kept for the window; else one per packet, the last window + 1
                seen_c[j] = _keep_and_intensity(
                    hist_t[me, j],
                    hist_p[me, j],
                    si[me, j],
                    tick if track else si[me, j, I_TICK],
                    phi,
                    wticks,
                    track,
                    dt,
                )
            if announce and fs[me, j, F_C] >= ANNOUNCEMENT:  # pairing.py: Announcement.heard
                seen_c[j] = fs[me, j, F_C]
        # my neighbours: those whose range estimate is within R (perception.py: update), in the table's order
        kept = 0
        for j in range(m):
            if seen_range[j] <= radius:
                seen_id[kept], seen_slot[kept], seen_range[kept] = seen_id[j], seen_slot[j], seen_range[j]
                seen_bearing[kept], seen_phi[kept], seen_c[kept] = seen_bearing[j], seen_phi[j], seen_c[j]
                kept += 1
        m = kept
        sensing = has_stim[me]
        # ---------------------------------------------------------- choose a leader (agents/pairing.py)
        chosen = NONE
        if pairs:
            if stim_leads and sensing:
                ri[me, RI_LEADER] = NONE
            else:
                best, best_score, c_best = NONE, -math.inf, 0.0
                lead = ri[me, RI_LEADER]
                lead_ok = False  # my leader is a candidate this tick (pairing.py: LeaderChoice.choose)
                for j in range(m):
                    s = seen_id[j]
                    if math.isnan(seen_phi[j]) or (avoid_mutual and si[me, seen_slot[j], I_PARTNER] == me):
                        continue
                    c = seen_c[j]
                    if c < c_star:
                        continue
                    if s == lead:
                        lead_ok = True
                    score = c / _max(seen_range[j], 1e-3) if by_range else c
                    if score < -math.inf:
                        continue
                    if score > best_score or (score == best_score and best != NONE and s < best):
                        best, best_score, c_best = s, score, c
                if lead_ok:
                    rf[me, R_LAST_OK] = t
                holding = False
                sticky = sticky_s > 0.0 and not t - rf[me, R_SINCE] >= sticky_s
                after = hold_after > 0.0 and not lead_ok and t - rf[me, R_LAST_OK] < hold_after
                if lead != NONE and (sticky or after):
                    for j in range(m):
                        if seen_id[j] == lead and not math.isnan(seen_phi[j]):
                            holding = True
                            break
                yields = False
                if holding and recruit_on and best != NONE and best != lead and c_best > ANNOUNCED_C:
                    found = -1
                    for j in range(m):
                        if seen_id[j] == lead:
                            found = j
                            break
                    if found < 0 or seen_c[found] < ANNOUNCEMENT:
                        yields = True
                    else:
                        for j in range(m):
                            if si[me, seen_slot[j], I_PARTNER] == lead:
                                yields = True
                                break
                if holding and not yields:
                    chosen = lead
                else:
                    if best != lead:
                        rf[me, R_SINCE] = t
                        rf[me, R_LAST_OK] = t
                    ri[me, RI_LEADER] = best
                    chosen = best
        # ---------------------------------------------------------- the four terms (controller.py: _terms)
        sx = sy = 0.0
        reach = near  # controller.py: _terms, fewer than at_least within it: the at_least nearest of any range
        if at_least > 0:
            within = 0
            for j in range(m):
                if _aligns(j, tick, recent, near, si, me, seen_slot, seen_range, seen_phi):
                    within += 1
            if within < at_least:
                reach = math.inf
        for j in range(m):
            if not _aligns(j, tick, recent, reach, si, me, seen_slot, seen_range, seen_phi):
                continue
            if reach != near:  # control_math.aligned_with: j's rank among those eq. 10 can read, a tie to the earlier
                rank = 0
                for i in range(m):
                    before = seen_range[i] < seen_range[j] or (seen_range[i] == seen_range[j] and i < j)
                    if before and _aligns(i, tick, recent, reach, si, me, seen_slot, seen_range, seen_phi):
                        rank += 1
                if rank >= at_least:
                    continue
            sx += _cos(seen_phi[j])
            sy += _sin(seen_phi[j])
        hx, hy = _normalize(sx, sy)  # eq. 10
        px = py = 0.0
        for j in range(m):
            if tick - si[me, seen_slot[j], I_ARRIVED] > recent:
                continue
            if bearing_dir:
                ang = seen_bearing[j]
            elif math.isnan(seen_phi[j]):
                continue
            else:
                ang = seen_phi[j]
            f = _force(seen_range[j], contact, min_gap, cm, k_f, two_s4, s_far)
            px += f * _cos(ang)
            py += f * _sin(ang)  # eq. 11-12
        dx = dy = 0.0
        if chosen != NONE:
            for j in range(m):
                if seen_id[j] == chosen:
                    if not math.isnan(seen_phi[j]):
                        lx, ly = _rotate(fs[me, seen_slot[j], F_AX], fs[me, seen_slot[j], F_AY], seen_phi[j])
                        if follow:
                            dx, dy = lx, ly
                        else:
                            dx, dy = lx - 1.0, ly - 0.0  # eq. 13 as printed: a_l - a_ic
                    break
        stx, sty = (stimulus[me, 0], stimulus[me, 1]) if sensing else (0.0, 0.0)  # eq. 14
        # ---------------------------------------------------------- the control vector and the command
        al = alpha if chosen == NONE else alpha_led  # controller.py: step, weights.follower_alignment
        ax = al * hx + beta * px + gamma * dx + eta * stx
        ay = al * hy + beta * py + gamma * dy + eta * sty
        ax, ay = _normalize(ax, ay)  # eq. 9
        if ax == 0.0 and ay == 0.0:
            ax, ay = 1.0, 0.0
        if ri[me, RI_HASPREV] and not control_filter >= 1.0:
            qx, qy = _rotate(rf[me, R_APX], rf[me, R_APY], -dtheta)
            mx, my = _normalize(
                control_filter * ax + (1.0 - control_filter) * qx, control_filter * ay + (1.0 - control_filter) * qy
            )
            ax, ay = (1.0, 0.0) if mx == 0.0 and my == 0.0 else (mx, my)
        rf[me, R_APX], rf[me, R_APY], ri[me, RI_HASPREV] = ax, ay, 1
        dot = ax * 1.0 + ay * 0.0
        v = dot * v_max if dot >= 0.0 else 0.0  # eq. 15
        w = _angular_speed(ax, ay, k_w, w_max)  # eq. 16
        kk = 60.0 / (2.0 * PI * wheel_radius)
        out[me, O_WL] = (v - 0.5 * w * wheel_base) * kk  # eq. 17-18
        out[me, O_WR] = (v + 0.5 * w * wheel_base) * kk
        c_own = abs(_wrap(dtheta)) / dt  # eq. 7, own
        if not (announce and sensing):
            rf[me, R_RECRUIT] = 1.0
            out[me, O_C] = c_own
        else:
            if recruit_factor > 1.0:
                named = False
                for j in range(m):
                    if si[me, seen_slot[j], I_PARTNER] == me:
                        named = True
                        break
                rf[me, R_RECRUIT] = 1.0 if named else _min(rf[me, R_RECRUIT] * recruit_factor, MAX_RECRUIT)
            out[me, O_C] = ANNOUNCED_C * rf[me, R_RECRUIT]
        out[me, O_W], out[me, O_AX], out[me, O_AY] = w, ax, ay
        out_partner[me] = chosen
        if views:
            terms = (c_own, out[me, O_C], hx, hy, px, py, dx, dy, stx, sty, ax, ay)
            for q in range(V_FIELDS):
                view_f[me, q] = terms[q]
            view_lead[me], view_m[me] = chosen, m
            for j in range(m):
                view_nb[me, j, 0], view_nb[me, j, 1], view_nb[me, j, 2] = seen_id[j], seen_range[j], seen_bearing[j]
                view_nb[me, j, 3], view_nb[me, j, 4] = seen_c[j], seen_phi[j]


MAX_STATE_BYTES = 1 << 30  # above this (at the start) the robots' own controllers run
INITIAL_SLOTS = 32  # neighbours a robot's table has room for at first; it grows as a tick needs


@njit(cache=True)
def _gather(offsets, senders, which, c, ax, ay, partner, b_off, b_id, b_val, pf, out_partner):
    """Each packet's payload fields, from its sender's broadcast of its tick (`which`: that tick's row of the
    columns), the bearing at which the sender heard the receiver the first it lists for it (Payload.bearing_of;
    NaN: none); whether any robot received its own packet."""
    own = False
    for r in range(offsets.shape[0] - 1):
        for p in range(offsets[r], offsets[r + 1]):
            k, s = which[p], senders[p]
            pf[p, P_C], pf[p, P_AX], pf[p, P_AY] = c[k, s], ax[k, s], ay[k, s]
            bji = math.nan
            for q in range(b_off[k, s], b_off[k, s + 1]):
                if b_id[q] == r:
                    bji = b_val[q]
                    break
            pf[p, P_BJI] = bji
            out_partner[p] = partner[k, s]
            own |= s == r
    return own


class BatchedControllers:
    """Every robot's controller of an in-process run, stepped together: `step` answers a tick's RxBatch with every
    robot's Tx. `pairing=False` is the flocking baseline (agents/flocking.py)."""

    def __init__(self, n: int, config: ControllerConfig, *, pairing: bool = True) -> None:
        pe = config.perception
        self.n, self.config, self.pairs = n, config, pairing
        self.cfg = config_record(config)
        self._platform: Any = None
        self._plat = np.zeros(3)
        self.rf = np.zeros((n, R_FIELDS))
        self.rf[:, R_RECRUIT] = 1.0
        self.ri = np.zeros((n, RI_FIELDS), dtype=np.int64)
        self.ri[:, RI_LEADER] = NONE
        self.hd_tick = np.full((n, HEADING_HISTORY_TICKS) if pe.track_headings else (n, 1), -1, dtype=np.int64)
        self.hd_val = np.zeros(self.hd_tick.shape)
        self.out, self.out_partner = np.zeros((n, O_FIELDS)), np.zeros(n, dtype=np.int64)
        self.slots = 0
        self._grow(min(n, INITIAL_SLOTS))
        self.views: ViewColumns | None = None  # the last step's Views of the robots its Rx asked (RxBatch.view)

    def _grow(self, slots: int) -> None:
        """Room for `slots` neighbours in every robot's table: the slot arrays made anew, what they hold kept."""
        n, pc, pe = self.n, self.config.pairing, self.config.perception
        r_hist, w_hist = max(1, pe.range_window_ticks) + 1, pc.relative_window_ticks + 2
        shapes = {
            "fs": ((n, slots, F_FIELDS), np.float64),
            "si": ((n, slots, I_FIELDS), np.int64),
            "order": ((n, slots), np.int64),
            "log_t": ((n, slots, r_hist), np.int64),
            "log_v": ((n, slots, r_hist), np.float64),
            "hist_t": ((n, slots, w_hist), np.int64),
            "hist_p": ((n, slots, w_hist), np.float64),
        }
        for name, (shape, dtype) in shapes.items():
            grown = np.zeros(shape, dtype=dtype)
            if self.slots:
                grown[:, : self.slots] = getattr(self, name)
            setattr(self, name, grown)
        self.slots = slots

    @staticmethod
    def state_bytes(n: int, config: ControllerConfig, slots: int = 0) -> int:
        """The controllers' state at `slots` neighbours a robot (default: the start's)."""
        hist = max(1, config.perception.range_window_ticks) + config.pairing.relative_window_ticks + 3
        heading = HEADING_HISTORY_TICKS if config.perception.track_headings else 1
        return 8 * n * ((slots or min(n, INITIAL_SLOTS)) * (F_FIELDS + I_FIELDS + 1 + 2 * hist) + 2 * heading)

    @classmethod
    def supports(cls, controller: str, config: Any, n: int) -> str | None:
        """Why this run cannot take the batched path, or None when it can."""
        from swarmsplit.agents.interface import BUILTIN

        if controller not in (BUILTIN["pairing"], BUILTIN["flocking"]):
            return f"the controller {controller} is neither the paper's nor the flocking baseline"
        if not isinstance(config, ControllerConfig):
            return "its preset is not the paper's controller's"
        if cls.state_bytes(n, config) > MAX_STATE_BYTES:
            return f"{n} robots' state would take more than {MAX_STATE_BYTES >> 20} MB"
        return None

    def _bind(self, platform: Any) -> None:
        """The robot's body and wheels, as its Rx says them (eq. 12, 17-18)."""
        self._plat = np.array([platform.wheel_base_m, platform.wheel_radius_m, platform.body_radius_m])
        self._platform = platform

    @staticmethod
    def _views(
        tick: int, asked: frozenset[int], f: np.ndarray, lead: np.ndarray, m: np.ndarray, nb: np.ndarray
    ) -> ViewColumns:
        """The Views of the robots asked, from the kernel's view columns (controller.py: view)."""
        keep = np.array(sorted(asked), dtype=np.int64)
        counts = m[keep]
        offsets = np.zeros(len(keep) + 1, dtype=np.int64)
        np.cumsum(counts, out=offsets[1:])
        heard = nb[keep][np.arange(nb.shape[1])[None, :] < counts[:, None]]  # robot by robot, in table order
        at = np.full(len(keep), tick, dtype=np.int64)
        return ViewColumns(keep, at, f[keep, 0], f[keep, 1], lead[keep], f[keep, 2:], offsets, heard)

    def step(self, tick: int, rx: Any) -> TxBatch:
        """Every robot's Tx of this tick, as columns, from the tick's RxBatch."""
        if rx.platform != self._platform:
            self._bind(rx.platform)
        pk = rx.packets
        n, n_pk = self.n, len(pk)
        senders, pk_ticks = np.ascontiguousarray(pk["sender"]), np.ascontiguousarray(pk["tick"])
        offsets = np.asarray(rx.offsets, dtype=np.int64)
        ticks = sorted(rx.payloads)
        which = (
            np.searchsorted(np.asarray(ticks, dtype=np.int64), pk_ticks)
            if len(ticks) > 1
            else np.zeros(n_pk, dtype=np.int64)
        )
        c, ax, ay, partner, b_off, b_id, b_val = _in_flight([rx.payloads[k] for k in ticks], n)
        pf = np.empty((n_pk, P_FIELDS))
        pf[:, P_RANGE], pf[:, P_BEARING] = pk["range"], pk["bearing"]
        partners = np.empty(n_pk, dtype=np.int64)
        own = _gather(offsets, senders, which, c, ax, ay, partner, b_off, b_id, b_val, pf, partners)
        odo = np.asarray(rx.odometry, dtype=np.float64).reshape(n, 2)
        stim, has_stim = np.zeros((n, 2)), np.zeros(n, dtype=np.bool_)
        for rid, v in rx.stimulus.items():
            stim[rid], has_stim[rid] = v, True
        ages = tick - np.ascontiguousarray(pk["measured"])
        need = (
            int((self.ri[:, RI_CNT] + np.diff(offsets)).max()) if n else 0
        )  # each table's size after this tick, at most
        if need > self.slots:
            self._grow(max(need, 2 * self.slots))
        view_out = (
            (True, np.empty((n, V_FIELDS)), np.empty(n, np.int64), np.zeros(n, np.int64), np.empty((n, self.slots, 5)))
            if rx.view
            else (False, *_NO_VIEW)
        )
        step_all(
            tick,
            rx.t,
            rx.dt,
            offsets,
            senders,
            pk_ticks,
            ages,
            partners,
            pf,
            odo,
            stim,
            has_stim,
            self.cfg,
            self._plat,
            self.pairs,
            self.fs,
            self.si,
            self.rf,
            self.ri,
            self.order,
            self.log_t,
            self.log_v,
            self.hist_t,
            self.hist_p,
            self.hd_tick,
            self.hd_val,
            self.out,
            self.out_partner,
            *view_out,
        )
        self.views = self._views(tick, rx.view, *view_out[1:]) if rx.view else None
        # each robot broadcasts the bearings it heard this tick (controller.py: heard_bearings), its own left out
        heard_id, heard_b, heard_off = senders, pf[:, P_BEARING], offsets
        if own:
            receiver = np.repeat(np.arange(n), np.diff(offsets))
            keep = senders != receiver
            heard_id, heard_b = senders[keep], heard_b[keep]
            heard_off = np.zeros(n + 1, dtype=np.int64)
            np.cumsum(np.bincount(receiver[keep], minlength=n), out=heard_off[1:])
        out = self.out
        payloads = PayloadTable.from_columns(
            out[:, O_C].copy(),
            out[:, O_W].copy(),
            out[:, O_AX].copy(),
            out[:, O_AY].copy(),
            self.out_partner.copy(),
            heard_off.copy(),
            heard_id.copy(),
            heard_b.copy(),
        )
        return TxBatch(tick, out[:, O_WL].copy(), out[:, O_WR].copy(), payloads)


_NO_VIEW = (np.empty((0, V_FIELDS)), np.empty(0, np.int64), np.empty(0, np.int64), np.empty((0, 0, 5)))


def _in_flight(tables: list[PayloadTable], n: int) -> tuple[np.ndarray, ...]:
    """The broadcasts of the ticks whose packets are in a tick's Rx, as the kernel reads them: c, ax, ay and partner
    a row per tick, the bearings of all in one column with each tick's offsets into it (a row per tick)."""
    if not tables:
        z = np.zeros((1, n))
        return z, z, z, np.zeros((1, n), np.int64), np.zeros((1, n + 1), np.int64), np.zeros(0, np.int64), np.zeros(0)
    cols = [t.columns() for t in tables]
    if len(cols) == 1:
        c, _w, ax, ay, partner, b_off, b_id, b_val = cols[0]
        return c[None], ax[None], ay[None], partner[None], b_off[None], b_id, b_val
    base = np.cumsum([0] + [len(col[6]) for col in cols[:-1]])
    return (
        np.stack([col[0] for col in cols]),
        np.stack([col[2] for col in cols]),
        np.stack([col[3] for col in cols]),
        np.stack([col[4] for col in cols]),
        np.stack([col[5] + b for col, b in zip(cols, base, strict=True)]),
        np.concatenate([col[6] for col in cols]),
        np.concatenate([col[7] for col in cols]),
    )
