"""The paper's flock-splitting controller of one robot, as its pipeline (docs/method.md, "The controller"):

    perceive (neighbour table, eq. 3 and 7) -> choose a leader (eq. 8) -> the four terms (eq. 10-14)
    -> the control vector (eq. 9) -> the wheel command (eq. 15-18) and the broadcast

It sees only what its range-and-bearing board received, its wheel odometry and, when it senses it, the
stimulus; it never learns a global position. It knows nothing of zenoh: the robot process (`agents.process`)
or the in-process transport feeds it.
"""

from __future__ import annotations

import math
from typing import ClassVar, NamedTuple, Protocol

try:
    from mypy_extensions import mypyc_attr
except ImportError:  # not compiled, and mypy's helper not installed: the decorator changes nothing

    def mypyc_attr(*_a: object, **_kw: object):  # type: ignore[no-untyped-def,misc]
        return lambda cls: cls


from swarmsplit.agents import control_math as cm
from swarmsplit.agents.config import ControllerConfig
from swarmsplit.agents.pairing import Announcement, LeaderChoice
from swarmsplit.agents.perception import NeighbourTable, Seen
from swarmsplit.bus_schema.messages import Payload, Rx, Tx, View
from swarmsplit.bus_schema.platform import Platform


class Decision(NamedTuple):
    """What the controller perceived and decided this tick, for the recording, logs and tests."""

    seen: list[Seen]
    leader: int | None
    c_own: float  # own turn rate (eq. 7 on odometry)
    c_sent: float  # the intensity broadcast (the announcement while one is made)
    h: cm.Vec
    p: cm.Vec
    d: cm.Vec
    s: cm.Vec
    a: cm.Vec
    v: float
    w: float


class PairingPolicy(Protocol):
    """Who a robot follows this tick (agents/pairing.py: LeaderChoice; agents/flocking.py: NoLeader)."""

    leader: int | None

    def reset(self) -> None: ...

    def choose(self, seen: list[Seen], *, t: float, sensing: bool) -> int | None: ...


@mypyc_attr(allow_interpreted_subclasses=True)  # the flocking baseline and plug-ins build on it
class PairingController:
    """Flocking with self-organized pairing (the paper's method), built from a `ControllerConfig` (a preset)."""

    Config: ClassVar[type[ControllerConfig]] = ControllerConfig

    def __init__(self, robot_id: int, config: ControllerConfig) -> None:
        self.robot_id = int(robot_id)
        self.config = config
        self.platform: Platform | None = None  # the robot's body and wheels, as its first Rx says (eq. 12, 17-18)
        pc = config.pairing
        pe, mo = config.perception, config.motion
        self.table = NeighbourTable(
            self.robot_id,
            memory_ticks=pe.neighbor_memory_ticks,
            intensity_source=pc.intensity_source,
            window_ticks=pc.relative_window_ticks,
            track_headings=pe.track_headings,
            range_window_ticks=pe.range_window_ticks,
            range_quantile=pe.range_quantile,
            extrapolate_turn=pe.extrapolate_turn,
            k_w=mo.k_w,
            w_max=mo.w_max,
            radius_m=pe.neighborhood_m,
        )
        self.pairing: PairingPolicy = LeaderChoice(self.robot_id, pc)
        self.announcement = Announcement(pc)
        self.reset()

    def reset(self) -> None:
        self.table.reset()
        self.pairing.reset()
        self.announcement.reset()
        self._a_prev: cm.Vec | None = None  # last tick's control vector, for motion.control_filter
        self.last: Decision | None = None

    def _bind(self, platform: Platform) -> None:
        """Eq. 12's force law for this body: the gap x = d - 2r is measured from the platform's radius."""
        f = self.config.force
        self._force = cm.force_law(
            law=f.law,
            units=f.units,
            sigma_m=f.sigma_m,
            k_f=f.k_f,
            body_radius_m=platform.body_radius_m,
            min_gap_m=f.min_gap_m,
        )
        self.platform = platform

    def step(self, rx: Rx) -> Tx:
        """One control period: Rx in, wheel command and broadcast out."""
        if rx.platform != self.platform:
            self._bind(rx.platform)
        seen = self.announcement.heard(self.table.update(rx))
        sensing = rx.stimulus is not None
        leader = self.pairing.choose(seen, t=rx.t, sensing=sensing)
        h, p, d, s = self._terms(seen, leader, rx)
        w8, mo = self.config.weights, self.config.motion
        alpha = w8.alpha if leader is None else w8.alpha * w8.follower_alignment  # x 1.0 is exact: off
        a = cm.control_vector(h, p, d, s, alpha=alpha, beta=w8.beta, gamma=w8.gamma, eta=w8.eta)  # eq. 9
        if self._a_prev is not None:
            a = cm.smooth(a, cm.rotate(self._a_prev, -rx.odometry[1]), mo.control_filter)
        self._a_prev = a
        v = cm.linear_speed(a, mo.v_max)  # eq. 15
        w = cm.angular_speed(a, mo.k_w, mo.w_max)  # eq. 16
        wl, wr = cm.wheel_rpm(v, w, rx.platform.wheel_base_m, rx.platform.wheel_radius_m)  # eq. 17-18
        c_own = cm.turn_rate(rx.odometry[1], rx.dt)  # eq. 7, own
        c_sent = self.announcement.broadcast_c(c_own, sensing=sensing, robot_id=self.robot_id, seen=seen)
        self.last = Decision(seen, leader, c_own, c_sent, h, p, d, s, a, v, w)
        partner = -1 if leader is None else leader
        payload = Payload(c=c_sent, w=w, a=a, bearings=heard_bearings(rx, self.robot_id), partner=partner)
        return Tx(robot_id=self.robot_id, tick=rx.tick, wheel_left_rpm=wl, wheel_right_rpm=wr, payload=payload)

    def _terms(self, seen: list[Seen], leader: int | None, rx: Rx) -> tuple[cm.Vec, cm.Vec, cm.Vec, cm.Vec]:
        """h, p, d and s of eq. 9, in my body frame."""
        recent = self.config.perception.flock_memory_ticks
        flock = seen if recent >= self.table.memory_ticks else [n for n in seen if n.silent <= recent]
        near = self.config.weights.alignment_m  # at R or more every neighbour (docs/method.md, "A nearer alignment")
        headed = [(n.range_m, n.phi) for n in flock if n.phi is not None]
        chosen = cm.aligned_with([r for r, _ in headed], near, self.config.weights.alignment_at_least)
        h = cm.alignment([headed[i][1] for i in chosen])  # eq. 10
        if self.config.force.direction == "bearing":
            p = cm.position_term([(n.range_m, n.bearing) for n in flock], self._force)  # eq. 11-12
        else:  # eq. 11 as printed: along theta_j, the relative heading of eq. 10
            p = cm.position_term([(n.range_m, n.phi) for n in flock if n.phi is not None], self._force)
        lead = next((n for n in seen if n.id == leader), None) if leader is not None else None
        # a_l from l's frame into mine: turned by the relative heading phi_il
        # (docs/method.md, "Readings of the paper's ambiguities": what a_l is)
        a_l = cm.rotate(lead.payload.a, lead.phi) if lead is not None and lead.phi is not None else None
        d = cm.pairing_term(a_l, self.config.pairing.term)  # eq. 13
        return h, p, d, cm.stimulus_term(rx.stimulus)  # eq. 14

    def view(self, tick: int) -> View | None:
        """What this robot perceived and decided at its last step, for the recording (bus_schema View)."""
        d = self.last
        if d is None:
            return None
        nan = math.nan
        seen = tuple((n.id, n.range_m, n.bearing, n.c, nan if n.phi is None else n.phi) for n in d.seen)
        return View(
            self.robot_id,
            tick,
            d.c_own,
            d.c_sent,
            -1 if d.leader is None else d.leader,
            (*d.h, *d.p, *d.d, *d.s, *d.a),
            seen,
        )


def heard_bearings(rx: Rx, robot_id: int) -> tuple[tuple[int, float], ...]:
    """The (id, bearing) of every neighbour heard this tick: what a robot broadcasts so that its neighbours can
    form eq. 3's relative heading."""
    return tuple((pk.sender, pk.bearing) for pk in rx.packets if pk.sender != robot_id)
