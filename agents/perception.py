"""Perception: what one robot knows of its neighbours, from what its range-and-bearing board received.

The first stage of the controller's pipeline (docs/method.md, "The controller"). Each tick the table takes
the packets of the tick's Rx, keeps the newest packet of every neighbour by the sender's tick (packets may
arrive late and out of order), forgets a neighbour `memory_ticks` after its last packet, and gives for each
neighbour what the later stages use: its range and bearing, its relative heading phi_ij (eq. 3) and its
stimulus intensity c_j (eq. 7).

With `track_headings` (docs/method.md, "Perception on the real board") it also keeps what a real board cannot
give every tick:

- a bearing measured some ticks ago is turned by the robot's own rotation since (its odometry): the
  neighbour is where it was, seen from a robot that has turned;
- the relative heading phi_ij is formed whenever j's broadcast carries j's bearing of me (a payload budget
  or a lost packet may leave it out for ticks), and between two such packets it is carried forward by the
  turn of each: mine from my odometry, j's from the control vector j broadcasts (eq. 16, with my own gains);
- the intensity c_j is the rate of change of that tracked phi_ij over the last `window_ticks` of my ticks.

With `range_window_ticks` > 1 the range is the median, in the log domain, of the measurements of the last
that many of the sender's ticks: a lognormal range noise is symmetric there, and the median drops outliers.
With `range_quantile` above 0.5 it is that quantile of them instead: a neighbour whose readings spread widely (the
real board's, close by) reads farther than their median, one whose readings agree reads as it is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

from swarmsplit.agents import control_math as cm
from swarmsplit.bus_schema.messages import Packet, Payload, Rx
from swarmsplit.runtime.detmath import exp, log

HEADING_HISTORY_TICKS = 1024  # my own odometric heading is kept this long, to turn old measurements


class Seen(NamedTuple):
    """One neighbour as this robot perceives it this tick (a named tuple: built for every neighbour every tick)."""

    id: int
    range_m: float  # centre distance (eq. 4-6, by its board; the log-domain median of several with a window)
    bearing: float  # bearing in my body frame now (eq. 2)
    phi: float | None  # relative heading phi_ij (eq. 3); None when unknown
    c: float  # stimulus intensity c_j (eq. 7), as the preset's intensity source gives it
    payload: Payload  # what j broadcast
    silent: int = 0  # ticks since its last packet arrived (0: heard this tick)


@dataclass(slots=True)
class _Entry:
    packet: Packet  # the newest packet heard from this neighbour
    arrived_tick: int
    measured_tick: int  # when the board measured its range and bearing
    phi_history: list[tuple[int, float]] = field(default_factory=list)  # (tick, phi_ij)
    log_ranges: list[tuple[int, float]] = field(default_factory=list)  # (sender's tick, log range)
    phi: float | None = None  # tracked relative heading (track_headings), as of `phi_tick`
    phi_tick: int = -1
    range_m: float = 0.0  # the range estimate, from the packets so far
    turn: float = 0.0  # its turn rate read from its control vector (eq. 16), track_headings and extrapolate_turn


class NeighbourTable:
    """The neighbour table of one robot: updated from each Rx, read as a list of `Seen`."""

    def __init__(
        self,
        robot_id: int,
        *,
        memory_ticks: int,
        intensity_source: str,
        window_ticks: int,
        track_headings: bool = False,
        range_window_ticks: int = 1,
        range_quantile: float = 0.5,
        extrapolate_turn: bool = True,
        k_w: float = 5.0,
        w_max: float = 6.28,
        radius_m: float = math.inf,
    ) -> None:
        if intensity_source not in ("broadcast", "relative"):
            raise ValueError(f"intensity source {intensity_source!r}: expected 'broadcast' or 'relative'")
        self.robot_id = robot_id
        self.memory_ticks = memory_ticks
        self.relative = intensity_source == "relative"
        self.window_ticks = window_ticks
        self.track = track_headings
        self.range_window = range_window_ticks
        self.range_quantile = range_quantile
        self.extrapolate = extrapolate_turn  # j's heading carried by its broadcast turn too (tracking only)
        self.k_w, self.w_max = k_w, w_max  # to read a neighbour's turn from its control vector (eq. 16)
        self.radius = radius_m  # R: a neighbour is one whose range estimate is within it (docs/method.md)
        self.reset()

    def reset(self) -> None:
        self._table: dict[int, _Entry] = {}  # in the order neighbours were first heard: the order of every sum
        self._heading = 0.0  # my own heading by odometry, from the first Rx
        self._headings: dict[int, float] = {}  # tick -> my odometric heading then

    def update(self, rx: Rx) -> list[Seen]:
        """Take this tick's packets; return every neighbour still known whose range estimate is within R, in the
        table's order (every entry is brought up to date, within R or not, so that leaving R loses no history)."""
        me, tick, table, track, window = self.robot_id, rx.tick, self._table, self.track, self.range_window
        q = self.range_quantile
        if track:
            self._heading += rx.odometry[1]
            self._headings[tick] = self._heading
            self._headings.pop(tick - HEADING_HISTORY_TICKS, None)
        fresh: set[int] = set()
        for pk in rx.packets:
            sender = pk.sender
            if sender == me:
                continue
            old = table.get(sender)
            if old is None:
                table[sender] = old = _Entry(pk, tick, tick - pk.age)
            elif pk.tick > old.packet.tick:  # a late packet older than the one kept is ignored
                old.packet, old.arrived_tick, old.measured_tick = pk, tick, tick - pk.age
            else:
                continue
            fresh.add(sender)
            if window > 1:
                logs = old.log_ranges
                logs.append((pk.tick, log(max(pk.range_m, 1e-6))))
                oldest = pk.tick - window
                while logs[0][0] <= oldest:
                    del logs[0]
                old.range_m = exp(_quantile([lr for _, lr in logs], q))
            else:
                old.range_m = pk.range_m
            if track and self.extrapolate:  # its turn is read only to carry its heading (else it stays 0)
                old.turn = cm.angular_speed(pk.payload.a, self.k_w, self.w_max)
        memory = self.memory_ticks
        for rid in [r for r, e in table.items() if tick - e.arrived_tick > memory]:
            del table[rid]
        if track:
            tracked = self._tracked
            every = [tracked(rid, e, rx, rid in fresh) for rid, e in table.items()]
        else:
            seen = self._seen
            every = [seen(rid, e, rx.dt, tick) for rid, e in table.items()]
        radius = self.radius
        return [n for n in every if n.range_m <= radius]  # N_i = {j : d_ij <= R}, d_ij my estimate

    # ------------------------------------------------------------------ as printed (one packet at a time)

    def _seen(self, rid: int, entry: _Entry, dt: float, tick: int) -> Seen:
        pk = entry.packet
        beta_ji = pk.payload.bearing_of(self.robot_id)
        phi = None if beta_ji is None else cm.relative_heading(pk.bearing, beta_ji)  # eq. 3
        if not self.relative:
            c = pk.payload.c  # j's own turn rate, as j broadcast it
        elif phi is None:
            c = 0.0  # no relative heading, no rate of change of it
        else:
            c = self._relative_intensity(entry, phi, dt)
        return Seen(rid, entry.range_m, pk.bearing, phi, c, pk.payload, tick - entry.arrived_tick)

    def _relative_intensity(self, entry: _Entry, phi: float, dt: float) -> float:
        """Record phi_ij at j's measuring tick and differentiate over the last `window_ticks` ticks (eq. 7)."""
        hist, tick = entry.phi_history, entry.packet.tick
        if not hist or hist[-1][0] != tick:
            hist.append((tick, phi))
            if len(hist) > self.window_ticks + 1:
                del hist[: -(self.window_ticks + 1)]
        return relative_intensity(hist, dt)

    # ------------------------------------------------------------------ tracked between packets

    def _tracked(self, rid: int, entry: _Entry, rx: Rx, fresh: bool) -> Seen:
        pk, tick, dt = entry.packet, rx.tick, rx.dt
        heading, headings = self._heading, self._headings
        turned = heading - headings.get(entry.measured_tick, heading)  # my rotation since it was measured
        bearing = cm.wrap(pk.bearing - turned)  # the neighbour where it was, seen from the robot as it is now
        w_j = entry.turn  # its turn, from its control vector (eq. 16); 0 without extrapolate_turn
        beta_ji = pk.payload.bearing_of(self.robot_id) if fresh else None
        if beta_ji is not None:
            # eq. 3 as of the measurement, then carried to now by both turns since
            age = tick - entry.measured_tick
            entry.phi = cm.wrap(cm.relative_heading(pk.bearing, beta_ji) - turned + w_j * age * dt)
            entry.phi_tick = tick
        elif entry.phi is not None and entry.phi_tick < tick:
            mine = heading - headings.get(entry.phi_tick, heading)
            entry.phi = cm.wrap(entry.phi - mine + w_j * (tick - entry.phi_tick) * dt)
            entry.phi_tick = tick
        phi = entry.phi
        if not self.relative:
            c = pk.payload.c
        elif phi is None:
            c = 0.0
        else:
            hist = entry.phi_history
            hist.append((tick, phi))
            oldest = tick - self.window_ticks
            while hist[0][0] < oldest:
                del hist[0]
            c = relative_intensity(hist, dt)
        return Seen(rid, entry.range_m, bearing, phi, c, pk.payload, tick - entry.arrived_tick)


def relative_intensity(hist: list[tuple[int, float]], dt: float) -> float:
    # eq. 7 on eq. 3's relative heading: c_j = |wrap(phi_ij(t1) - phi_ij(t0))| / (t1 - t0), over j's history
    if len(hist) < 2 or hist[-1][0] == hist[0][0]:
        return 0.0
    (t0, p0), (t1, p1) = hist[0], hist[-1]
    return abs(cm.wrap(p1 - p0)) / ((t1 - t0) * dt)


def _quantile(values: list[float], q: float) -> float:
    """The q-quantile of values, linear between order statistics; at q = 0.5 the median, as it always was."""
    s = sorted(values)
    n = len(s)
    if q == 0.5:
        return s[n // 2] if n % 2 else 0.5 * (s[n // 2 - 1] + s[n // 2])
    pos = q * (n - 1)
    i = int(pos)
    if i >= n - 1:
        return s[n - 1]
    return s[i] + (pos - i) * (s[i + 1] - s[i])
