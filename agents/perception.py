"""Perception: what one robot knows of its neighbours, from what its range-and-bearing board received.

The first stage of the controller's pipeline (docs/method.md, "The controller"): each tick the table takes
the packets of the tick's Rx, keeps the newest packet of every neighbour (packets may arrive late and out of
order), forgets a neighbour `memory_ticks` after its last packet, and gives for each neighbour what the later
stages use: its measured range and bearing, its relative heading phi_ij (eq. 3) when it reported a bearing of
me, and its stimulus intensity c_j (eq. 7).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

from agents import control_math as cm
from bus_schema.messages import Packet, Payload, Rx


class Seen(NamedTuple):
    """One neighbour as this robot perceives it this tick (a named tuple: built for every neighbour every tick)."""

    id: int
    range_m: float  # measured centre distance (eq. 4-6, by its board)
    bearing: float  # measured bearing in my body frame (eq. 2)
    phi: float | None  # relative heading phi_ij (eq. 3); None when j reported no bearing of me
    c: float  # stimulus intensity c_j (eq. 7), as the preset's intensity source gives it
    payload: Payload  # what j broadcast


@dataclass(slots=True)
class _Entry:
    packet: Packet  # the newest packet heard from this neighbour
    arrived_tick: int
    phi_history: list[tuple[int, float]] = field(default_factory=list)  # (j's measuring tick, phi_ij)


class NeighbourTable:
    """The neighbour table of one robot: updated from each Rx, read as a list of `Seen`."""

    def __init__(self, robot_id: int, *, memory_ticks: int, intensity_source: str, window_ticks: int) -> None:
        if intensity_source not in ("broadcast", "relative"):
            raise ValueError(f"intensity source {intensity_source!r}: expected 'broadcast' or 'relative'")
        self.robot_id = robot_id
        self.memory_ticks = memory_ticks
        self.relative = intensity_source == "relative"
        self.window_ticks = window_ticks
        self._table: dict[int, _Entry] = {}  # in the order neighbours were first heard: the order of every sum

    def reset(self) -> None:
        self._table = {}

    def update(self, rx: Rx) -> list[Seen]:
        """Take this tick's packets; return every neighbour still known, in the table's order."""
        me, tick, table = self.robot_id, rx.tick, self._table
        for pk in rx.packets:
            if pk.sender == me:
                continue
            old = table.get(pk.sender)
            if old is None:
                table[pk.sender] = _Entry(pk, tick)
            elif pk.tick > old.packet.tick:  # a late packet older than the one kept is ignored
                old.packet, old.arrived_tick = pk, tick
        for rid in [r for r, e in table.items() if tick - e.arrived_tick > self.memory_ticks]:
            del table[rid]
        return [self._seen(rid, e, rx.dt) for rid, e in table.items()]

    def _seen(self, rid: int, entry: _Entry, dt: float) -> Seen:
        pk = entry.packet
        beta_ji = pk.payload.bearing_of(self.robot_id)
        phi = None if beta_ji is None else cm.relative_heading(pk.bearing, beta_ji)  # eq. 3
        if not self.relative:
            c = pk.payload.c  # j's own turn rate, as j broadcast it
        elif phi is None:
            c = 0.0  # no relative heading, no rate of change of it
        else:
            c = self._relative_intensity(entry, phi, dt)
        return Seen(rid, pk.range_m, pk.bearing, phi, c, pk.payload)

    def _relative_intensity(self, entry: _Entry, phi: float, dt: float) -> float:
        """Record phi_ij at j's measuring tick and differentiate over the last `window_ticks` ticks (eq. 7)."""
        hist, tick = entry.phi_history, entry.packet.tick
        if not hist or hist[-1][0] != tick:
            hist.append((tick, phi))
            if len(hist) > self.window_ticks + 1:
                del hist[: -(self.window_ticks + 1)]
        return relative_intensity(hist, dt)


def relative_intensity(hist: list[tuple[int, float]], dt: float) -> float:
    # eq. 7 on eq. 3's relative heading: c_j = |wrap(phi_ij(t1) - phi_ij(t0))| / (t1 - t0), over j's history
    if len(hist) < 2 or hist[-1][0] == hist[0][0]:
        return 0.0
    (t0, p0), (t1, p1) = hist[0], hist[-1]
    return abs(cm.wrap(p1 - p0)) / ((t1 - t0) * dt)
