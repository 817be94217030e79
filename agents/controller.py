"""The flock-splitting controller of one robot: perception (Rx) -> wheel command and broadcast (Tx).

It sees only what its range-and-bearing board received, its wheel odometry and, when it senses
it, the stimulus; it never learns a global position. It knows nothing of zenoh: the agent process
(`agents.process`) or the in-process transport feeds it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from agents import control_math as cm
from agents.config import ControllerConfig
from bus_schema.messages import Packet, Payload, Rx, Tx
from bus_schema.platform import EPUCK, Platform

ANNOUNCED_C = 1000.0  # pairing.announce_stimulus: the c a sensing robot broadcasts, rad/s
ANNOUNCEMENT = 100.0  # a broadcast c at least this high is an announcement: no robot turns this fast
MAX_RECRUIT = 1e5  # pairing.announce_recruit: the announcement grows to at most this many times ANNOUNCED_C


@dataclass(slots=True)
class _Neighbour:
    packet: Packet
    arrived_tick: int
    range_m: float  # moving average of the measured range (perception.range_filter)
    phi_history: list[tuple[int, float]] | None = None  # (tick, phi_ij) for pairing.intensity_source = relative


class Decision(NamedTuple):
    """What the controller decided this tick, for logs and tests (a named tuple: built every tick)."""

    c_self: float
    leader: int | None
    h: cm.Vec
    p: cm.Vec
    d: cm.Vec
    s: cm.Vec
    a: cm.Vec
    v: float
    w: float


class Controller:
    """State and control step of one robot (ARGoS-style: reset / step)."""

    def __init__(self, robot_id: int, config: ControllerConfig, platform: Platform = EPUCK) -> None:
        self.robot_id = int(robot_id)
        self.config = config
        self.platform = platform
        self._force = cm.force_law(
            law=config.force.law,
            units=config.force.units,
            sigma_m=config.force.sigma_m,
            k_f=config.force.k_f,
            robot_radius_m=platform.robot_radius_m,
            min_gap_m=config.force.min_gap_m,
        )
        self._deadband = math.radians(config.motion.turn_deadband_deg)
        self.reset()

    def reset(self) -> None:
        self._neighbours: dict[int, _Neighbour] = {}
        self._leader: int | None = None
        self._leader_since: float = 0.0
        self._leader_score: float = 0.0
        self._leader_c: float = 0.0  # the leader's intensity c_l when it was picked
        self._yielded = False  # the current leader was taken from a sticky hold (pairing.sticky_yield_once)
        self._epoch = 0  # re-pairing calls heard (pairing.repair_on_onset)
        self._repair_at: float | None = None  # when the next re-pairing drops the sticky hold
        self._sensing = False  # sensed the stimulus at the previous step
        self._c_hold = 0.0
        self._c_sent = 0.0
        self._recruit = 1.0  # pairing.announce_recruit: how much my announcement is raised
        self._a_prev: cm.Vec | None = None
        self._lost_vec: cm.Vec | None = None  # the leader's last seen control vector, in my frame
        self.last: Decision | None = None

    # ------------------------------------------------------------------ perception

    def _update_neighbours(self, rx: Rx) -> None:
        lam = self.config.perception.range_filter
        me, tick, known = self.robot_id, rx.tick, self._neighbours
        for pk in rx.packets:
            sender = pk.sender
            if sender == me:
                continue
            old = known.get(sender)
            if old is None:
                known[sender] = _Neighbour(pk, tick, pk.range_m)
            elif pk.tick > old.packet.tick:  # packets may arrive out of order: keep the newest
                old.range_m = lam * pk.range_m + (1.0 - lam) * old.range_m
                old.packet, old.arrived_tick = pk, tick
        memory = self.config.perception.neighbor_memory_ticks
        for rid in [r for r, n in known.items() if tick - n.arrived_tick > memory]:
            del known[rid]

    def _relative_headings(self, packets: list[Packet]) -> dict[int, float]:
        """phi_ij of eq. 3 for every neighbour j that reported a bearing of me."""
        me, out = self.robot_id, {}
        lag = self.config.perception.dt if self.config.perception.heading_lag_compensation else None
        for pk in packets:
            beta_ji = pk.payload.bearing_of(me)
            if beta_ji is None:
                continue
            if lag is not None:
                # j measured me one tick before it sent; since then it turned by its commanded w * dt
                beta_ji -= pk.payload.w * lag
            out[pk.sender] = cm.relative_heading(pk.bearing, beta_ji)
        return out

    # ------------------------------------------------------------------ control step

    def step(self, rx: Rx) -> Tx:
        """One control period: eq. 3 and 7-18."""
        cfg = self.config
        self._update_neighbours(rx)
        c_turn = cm.turn_rate(rx.odometry[1], cfg.perception.dt)  # eq. 7, own
        pc = cfg.pairing
        if pc.hold_s > 0.0:
            self._c_hold = max(c_turn, self._c_hold * math.exp(-cfg.perception.dt / pc.hold_s))
        else:
            self._c_hold = c_turn
        # compare candidates with what I broadcast last (relayed intensity included), not only my own turn
        c_self = max(self._c_hold, self._c_sent)

        if pc.repair_on_onset:
            self._hear_repair(rx)
        neighbours = list(self._neighbours.values())
        packets = [n.packet for n in neighbours]
        known = self._relative_headings(packets)
        if pc.intensity_source == "relative":
            intensity = self._record_relative(known)
        else:
            intensity = {pk.sender: pk.payload.c for pk in packets}
        if pc.announce_stimulus:  # a neighbour that announces the stimulus is as excited as it says
            intensity.update((pk.sender, pk.payload.c) for pk in packets if pk.payload.c >= ANNOUNCEMENT)

        radius = cfg.perception.alignment_radius_m
        if cfg.perception.alignment_weight == "inverse_range":
            rngs = {rid: self._neighbours[rid].range_m for rid in known}
            h = cm.weighted_alignment(
                (phi, 1.0 / max(rngs[rid], 1e-3)) for rid, phi in known.items() if radius <= 0.0 or rngs[rid] <= radius
            )
        else:
            near = [phi for rid, phi in known.items() if radius <= 0.0 or self._neighbours[rid].range_m <= radius]
            h = cm.alignment(near)
        p = cm.position_term([(n.range_m, n.packet.bearing) for n in neighbours], self._force)

        ghost = (
            pc.keep_lost_leader
            and self._leader is not None
            and self._leader not in known
            and self._lost_vec is not None
            and rx.t - self._leader_since < pc.sticky_s
        )
        if cfg.pairing.stimulated_leads and rx.stimulus is not None:
            leader = self._leader = None
        elif ghost:
            leader = self._leader
        else:
            leader = self._pick_leader(packets, known, intensity, c_self, rx.t)
        leader_vec, leader_bearing = None, 0.0
        if ghost and leader is not None and self._lost_vec is not None:
            # out of sight within the hold: keep its last known direction, turned back by my own rotation
            leader_vec = cm.rotate(self._lost_vec, -rx.odometry[1])
            self._lost_vec = leader_vec
        elif leader is not None:
            lpk = self._neighbours[leader].packet
            leader_vec = cm.rotate(lpk.payload.a, known[leader])  # a_l from l's frame into mine (DESIGN 2.3)
            leader_bearing = lpk.bearing
            self._lost_vec = leader_vec
        d = cm.pairing_term(leader_vec, cfg.pairing.term, leader_bearing)
        s = cm.stimulus_term(rx.stimulus)

        w8 = cfg.weights
        a = cm.control_vector(h, p, d, s, alpha=w8.alpha, beta=w8.beta, gamma=w8.gamma, eta=w8.eta)
        lam = cfg.motion.control_filter
        if lam < 1.0 and self._a_prev is not None:
            # moving average in a fixed frame: last tick's vector, turned back by my own odometry
            prev = cm.rotate(self._a_prev, -rx.odometry[1])
            a = cm.normalize((lam * a[0] + (1.0 - lam) * prev[0], lam * a[1] + (1.0 - lam) * prev[1]))
            if a == (0.0, 0.0):
                a = cm.HEADING
        self._a_prev = a
        v = cm.linear_speed(a, cfg.motion.v_max)
        w = cm.angular_speed(a, cfg.motion.k_w, cfg.motion.w_max, self._deadband)
        wl, wr = cm.wheel_rpm(v, w, self.platform.wheel_base_m, self.platform.wheel_radius_m)
        self.last = Decision(c_self, leader, h, p, d, s, a, v, w)

        c_out = self._c_hold
        if leader is not None and pc.relay_decay > 0.0:
            c_out = max(c_out, pc.relay_decay * self._neighbours[leader].packet.payload.c)
        if pc.announce_stimulus and rx.stimulus is not None:
            if pc.announce_recruit > 1.0:  # no neighbour follows me: announce louder, until one does
                followed = _followed(packets, self.robot_id)
                self._recruit = 1.0 if followed else min(self._recruit * pc.announce_recruit, MAX_RECRUIT)
            c_out = ANNOUNCED_C * self._recruit
        else:
            self._recruit = 1.0
        self._c_sent = c_out
        fresh = [pk for pk in rx.packets if pk.sender != self.robot_id]
        payload = Payload(
            c=c_out,
            w=w,
            a=a,
            bearings=tuple((pk.sender, pk.bearing) for pk in fresh),
            partner=-1 if leader is None else leader,
            epoch=self._epoch,
        )
        return Tx(robot_id=self.robot_id, tick=rx.tick, wheel_left_rpm=wl, wheel_right_rpm=wr, payload=payload)

    def _hear_repair(self, rx: Rx) -> None:
        """pairing.repair_on_onset: call a re-pairing when I start sensing the stimulus, relay the highest epoch
        heard, and schedule the re-pick when the epoch rises."""
        epoch = self._epoch
        sensing = rx.stimulus is not None
        if sensing and not self._sensing:
            epoch += 1
        self._sensing = sensing
        heard = max((pk.payload.epoch for pk in rx.packets if pk.sender != self.robot_id), default=0)
        epoch = max(epoch, heard)
        if epoch > self._epoch:
            self._epoch = epoch
            pc = self.config.pairing
            offset = (self.robot_id * 0.6180339887498949) % 1.0  # a fixed, well spread fraction per robot
            self._repair_at = rx.t + pc.repair_delay_s + pc.repair_spread_s * offset

    def _record_relative(self, known: dict[int, float]) -> dict[int, float]:
        """Append each phi_ij to j's history (pairing.relative_window_ticks long); return every c_j."""
        keep = self.config.pairing.relative_window_ticks + 1
        dt, out = self.config.perception.dt, {}
        for rid, phi in known.items():
            nb = self._neighbours[rid]
            hist = nb.phi_history
            if hist is None:
                hist = nb.phi_history = []
            tick = nb.packet.tick
            if not hist or hist[-1][0] != tick:
                hist.append((tick, phi))
                if len(hist) > keep:
                    del hist[:-keep]
            out[rid] = _relative_intensity(hist, dt)
        return out

    def _taken(self, packets: list[Packet]) -> set[int]:
        """Neighbours I may not follow (pairing.exclusive): those another neighbour already follows, except my
        own leader while no neighbour with a lower id follows it too (two picked it at once: the lower keeps it)."""
        me = self.robot_id
        lowest: dict[int, int] = {}  # leader -> lowest id among the others that follow it
        for pk in packets:
            lead = pk.payload.partner
            if lead >= 0 and lead != me:
                lowest[lead] = min(lowest.get(lead, pk.sender), pk.sender)
        return {lead for lead, k in lowest.items() if lead != self._leader or k < me}

    def _may_leave(self, packets: list[Packet], intensity_of: dict[int, float]) -> bool:
        """pairing.announce_recruit: leave my leader for an announcer no one follows only if that leaves no announcer
        alone in turn: my leader announces nothing, or another neighbour follows it too."""
        lead = self._leader
        if lead is None or intensity_of.get(lead, 0.0) < ANNOUNCEMENT:
            return True
        return _followed(packets, lead)  # my neighbours' packets: never my own, so another follows it

    def _pick_leader(
        self, packets: list[Packet], known: dict[int, float], intensity_of: dict[int, float], c_self: float, t: float
    ) -> int | None:
        pc = self.config.pairing
        taken = self._taken(packets) if pc.exclusive else set()
        if self._leader in taken:
            self._leader = None  # a lower id follows my leader too: it keeps it, I pick again
        candidates = []
        intensity: dict[int, float] = {}  # c_j of each candidate, before scoring
        for pk in packets:
            if pk.sender not in known or (pc.avoid_mutual and pk.payload.partner == self.robot_id):
                continue
            if pk.sender in taken:
                continue
            rng = self._neighbours[pk.sender].range_m
            if (pc.radius_m > 0.0 and rng > pc.radius_m) or (pc.require_more_excited and pk.payload.c <= c_self):
                continue
            c = intensity_of[pk.sender]
            if pc.threshold_on == "intensity" and c < pc.c_star:
                continue
            intensity[pk.sender] = c
            if pc.score == "intensity_over_range":
                c = c / max(rng, 1e-3)
            elif pc.score == "nearest":
                c = 1.0 / max(rng, 1e-3)
            candidates.append((pk.sender, c))
        best = cm.select_leader(candidates, pc.c_star if pc.threshold_on == "score" else -math.inf)  # eq. 8
        repair = self._repair_at is not None and t >= self._repair_at - 1e-9
        if repair:
            self._repair_at = None
        held = t - self._leader_since
        sticky = (
            not repair
            and pc.sticky_s > 0.0
            and self._leader in known
            and pc.sticky_grace_s <= held < pc.sticky_s
            and self._leader_c >= pc.sticky_min_c
        )
        if sticky:
            stronger = (
                best is not None
                and best != self._leader
                and (
                    (pc.sticky_yields and dict(candidates)[best] > pc.sticky_yield_factor * self._leader_score)
                    or (
                        pc.sticky_yield_c > 0.0
                        and intensity[best] >= pc.sticky_yield_c
                        and not (pc.sticky_yield_once and self._yielded)
                    )
                    # pairing.announce_recruit: an announcer no one follows calls louder, and a hold yields to it
                    or (
                        pc.announce_recruit > 1.0
                        and intensity[best] > ANNOUNCED_C
                        and self._may_leave(packets, intensity_of)
                    )
                )
            )
            if not stronger:
                return self._leader
            self._yielded = True
        else:
            self._yielded = False  # a free pick: the next hold may yield again
        c_best = intensity.get(best, 0.0) if best is not None else 0.0
        # a new leader, or (sticky_min_c) the same one picked again now excited enough to be held: the hold starts
        if repair or best != self._leader or (self._leader_c < pc.sticky_min_c <= c_best):
            self._leader_since = t
            self._leader_score = dict(candidates)[best] if best is not None else 0.0
            self._leader_c = c_best
        self._leader = best
        return best


def _followed(packets: list[Packet], robot_id: int) -> bool:
    # does any of these neighbours name robot_id as its leader (its broadcast partner)?
    return any(pk.payload.partner == robot_id for pk in packets)


def _relative_intensity(hist: list[tuple[int, float]], dt: float) -> float:
    # eq. 7 on eq. 3's relative heading: c_j = |wrap(phi_ij(t1) - phi_ij(t0))| / (t1 - t0), over j's history
    if len(hist) < 2 or hist[-1][0] == hist[0][0]:
        return 0.0
    (t0, p0), (t1, p1) = hist[0], hist[-1]
    return abs(cm.wrap(p1 - p0)) / ((t1 - t0) * dt)
