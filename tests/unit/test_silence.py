"""Lockstep's rule for a robot that is alive but silent (world/links.py: Silence), alone and inside the world's
zenoh link: after SILENT_AFTER missed ticks it is no longer waited for, and its first reply again, even a late
one, makes it awaited from the next tick."""

from __future__ import annotations

import time
from types import SimpleNamespace

from swarmsplit.bus_schema.keys import Keys
from swarmsplit.bus_schema.messages import Tx, encode
from swarmsplit.world.links import SILENT_AFTER, Silence, ZenohWorldLink


def test_a_robot_is_no_longer_awaited_after_the_silent_ticks_and_awaited_again_once_it_answers():
    s = Silence(3)
    alive = {0, 1, 2}
    for tick in range(SILENT_AFTER - 1):
        s.end_tick(tick, {0, 2})
        assert s.awaited(alive) == alive  # fewer than SILENT_AFTER missed ticks: still waited for
    s.end_tick(SILENT_AFTER - 1, {0, 2})
    assert s.awaited(alive) == {0, 2}
    assert s.events == [{"id": 1, "event": "silent", "tick": SILENT_AFTER - 1}]
    for tick in range(SILENT_AFTER, 10):
        s.end_tick(tick, {0, 2})  # still silent: no second event
    s.heard(1, 10)  # a reply too late for tick 10
    assert s.awaited(alive) == alive and s.events[-1] == {"id": 1, "event": "answering", "tick": 11}
    assert len(s.events) == 2


def test_a_robot_that_answers_in_between_is_never_silent_and_a_new_process_starts_afresh():
    s = Silence(2)
    for tick in range(20):
        s.end_tick(tick, {0} if tick % SILENT_AFTER else {0, 1})  # misses SILENT_AFTER - 1 in a row at most
    assert s.silent == set() and s.events == []
    for tick in range(20, 20 + SILENT_AFTER):
        s.end_tick(tick, {0})
    assert s.silent == {1}
    s.rejoined(1)
    assert s.awaited({0, 1}) == {0, 1} and s.misses[1] == 0


class FakeBus:
    """What ZenohWorldLink declares on: its subscribers' callbacks by key; what it publishes on a key in
    `answer` is answered at once by that function."""

    def __init__(self) -> None:
        self.callbacks: dict[str, object] = {}
        self.answer: dict[str, object] = {}

    def publisher(self, key: str) -> SimpleNamespace:
        return SimpleNamespace(put=lambda data, key=key: self.answer[key]() if key in self.answer else None)

    def subscriber(self, key: str, callback) -> None:
        self.callbacks[key] = callback

    def watch_liveliness(self, key: str, callback, history: bool = False) -> None:
        self.callbacks["alive"] = callback

    def token(self, key: str) -> None:
        pass


class TwoRx:
    def encode(self) -> dict[int, bytes]:
        return {0: b"rx", 1: b"rx"}


def _sample(data: bytes) -> SimpleNamespace:
    return SimpleNamespace(payload=SimpleNamespace(to_bytes=lambda: data))


def test_the_worlds_link_stops_waiting_for_a_hung_robot_and_waits_again_after_its_late_reply():
    import zenoh

    bus, keys = FakeBus(), Keys("silence")
    link = ZenohWorldLink(bus, keys, 2)
    for rid in (0, 1):
        bus.callbacks["alive"](SimpleNamespace(key_expr=keys.alive_robot(rid), kind=zenoh.SampleKind.PUT))

    def reply(rid: int, tick: int) -> None:
        bus.callbacks[keys.tx(rid)](
            _sample(encode(Tx(robot_id=rid, tick=tick, wheel_left_rpm=0.0, wheel_right_rpm=0.0)))
        )

    bus.answer[keys.rx(0)] = lambda: reply(0, link._tick)  # robot 0 answers every tick at once
    for tick in range(SILENT_AFTER):  # robot 1 hangs: each of these ticks waits its timeout for it
        assert link._awaited() == {0, 1}
        assert set(link.exchange(tick, TwoRx(), 0.01)) == {0}
    assert link._awaited() == {0} and link.silence.silent == {1}
    t0 = time.monotonic()
    assert set(link.exchange(SILENT_AFTER, TwoRx(), 5.0)) == {0}
    assert time.monotonic() - t0 < 2.0  # not waited for: the tick ends with robot 0's reply, not the 5 s timeout
    reply(1, 1)  # it answers again, late (tick 1 is long over)
    assert link.stats.late == 1 and link._awaited() == {0, 1}
    events = [(e["id"], e["event"], e["tick"]) for e in link.events]
    assert events == [
        (0, "joined", 0),
        (1, "joined", 0),
        (1, "silent", SILENT_AFTER - 1),
        (1, "answering", SILENT_AFTER + 1),
    ]
