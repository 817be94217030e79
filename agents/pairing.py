"""Choosing a leader: the pairing policy of eq. 8, and the stimulus announcement (beyond the paper).

The second stage of the controller's pipeline (docs/method.md, "The controller"). `LeaderChoice` picks the
neighbour to follow among those the robot perceives; `Announcement` is what `pairing.announce_stimulus` adds:
a robot that senses the stimulus says so in the intensity it broadcasts, and its neighbours believe it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from swarmsplit.agents import control_math as cm
from swarmsplit.agents.config import Pairing
from swarmsplit.agents.perception import Seen

ANNOUNCED_C = 1000.0  # pairing.announce_stimulus: the c a sensing robot broadcasts, rad/s
ANNOUNCEMENT = 100.0  # a broadcast c at least this high is an announcement: no robot turns this fast
MAX_RECRUIT = 1e5  # pairing.announce_recruit: the announcement grows to at most this many times ANNOUNCED_C


def followed(seen: Sequence[Seen], robot_id: int) -> bool:
    """Does any of these neighbours name robot_id as its leader (its broadcast partner)?"""
    return any(n.payload.partner == robot_id for n in seen)


class Announcement:
    """pairing.announce_stimulus and pairing.announce_recruit: what a sensing robot broadcasts as its c, and how
    a neighbour's announced c is read."""

    def __init__(self, config: Pairing) -> None:
        self.on = config.announce_stimulus
        self.recruit_factor = config.announce_recruit
        self.reset()

    def reset(self) -> None:
        self._recruit = 1.0  # how much my announcement is raised

    def heard(self, seen: list[Seen]) -> list[Seen]:
        """A neighbour that announces the stimulus is as excited as it says, whatever I measure of it."""
        if not self.on:
            return seen
        return [n._replace(c=n.payload.c) if n.payload.c >= ANNOUNCEMENT else n for n in seen]

    def broadcast_c(self, own_c: float, *, sensing: bool, robot_id: int, seen: list[Seen]) -> float:
        """The intensity I broadcast: my own turn rate, or while I sense the stimulus the announcement, raised
        a tick at a time while no neighbour follows me."""
        if not (self.on and sensing):
            self._recruit = 1.0
            return own_c
        if self.recruit_factor > 1.0:
            self._recruit = 1.0 if followed(seen, robot_id) else min(self._recruit * self.recruit_factor, MAX_RECRUIT)
        return ANNOUNCED_C * self._recruit


class LeaderChoice:
    """Eq. 8 with a hold: l_i = argmax over the candidates of their score, among the neighbours with c_j >= c*;
    with `sticky_s` the leader is kept while in range for up to that long."""

    def __init__(self, robot_id: int, config: Pairing) -> None:
        self.robot_id = robot_id
        self.c_star = config.c_star
        self.by_range = config.score == "intensity_over_range"
        self.avoid_mutual = config.avoid_mutual
        self.sticky_s = config.sticky_s
        self.hold_after_s = config.hold_after_s
        self.stimulated_leads = config.stimulated_leads
        self.recruit = config.announce_recruit > 1.0
        self.reset()

    def reset(self) -> None:
        self.leader: int | None = None
        self._since = 0.0  # when the current leader was picked
        self._last_ok = 0.0  # when the current leader last was a candidate (c_j >= c*): pairing.hold_after_s

    def choose(self, seen: list[Seen], *, t: float, sensing: bool) -> int | None:
        """The neighbour to follow this tick, or None."""
        if self.stimulated_leads and sensing:
            self.leader = None  # a robot that senses the stimulus leads (the hold's start is kept)
            return None
        best, c_best, c_of = self._best(seen)
        leader_ok = self.leader is not None and self.leader in c_of
        if leader_ok:
            self._last_ok = t
        if self._holding(seen, t, leader_ok) and not self._yields_to(best, c_best, seen):
            return self.leader
        if best != self.leader:
            self._since = t
            self._last_ok = t
        self.leader = best
        return best

    def _best(self, seen: list[Seen]) -> tuple[int | None, float, dict[int, float]]:
        """The best candidate (eq. 8), its c_j, and every candidate's c_j."""
        me, candidates, c_of = self.robot_id, [], {}
        for n in seen:
            if n.phi is None or (self.avoid_mutual and n.payload.partner == me):
                continue  # no relative heading (eq. 3 needs j's bearing of me), or j follows me
            if n.c < self.c_star:
                continue
            c_of[n.id] = n.c
            candidates.append((n.id, n.c / max(n.range_m, 1e-3) if self.by_range else n.c))
        best = cm.select_leader(candidates, -math.inf)
        return best, (c_of[best] if best is not None else 0.0), c_of

    def _holding(self, seen: list[Seen], t: float, leader_ok: bool) -> bool:
        """A hold in force, while the leader is still perceived with a heading: sticky (picked less than sticky_s
        ago), or past it (no longer a candidate, and one less than hold_after_s ago)."""
        if self.leader is None:
            return False
        sticky = self.sticky_s > 0.0 and t - self._since < self.sticky_s
        after = self.hold_after_s > 0.0 and not leader_ok and t - self._last_ok < self.hold_after_s
        if not (sticky or after):
            return False
        return any(n.id == self.leader and n.phi is not None for n in seen)

    def _yields_to(self, best: int | None, c_best: float, seen: list[Seen]) -> bool:
        """pairing.announce_recruit: a hold yields to an announcer calling louder (no one follows it), unless I
        am the only follower of an announcing leader (no announcer is left alone in turn)."""
        if not self.recruit or best is None or best == self.leader or c_best <= ANNOUNCED_C:
            return False
        lead = next((n for n in seen if n.id == self.leader), None)
        if lead is None or lead.c < ANNOUNCEMENT:
            return True
        return followed(seen, lead.id)  # my neighbours' packets, never my own: so another follows it
