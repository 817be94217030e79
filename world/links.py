"""How the world reaches its robots: one small interface, two transports.

`exchange(tick, rx, timeout)` sends every robot its tick-k Rx and returns the valid tick-k replies that came
back in time. `rx` is a tick's `RxBatch` (or `RxMessages`): it gives the wire bytes (`encode()`) or the
messages (`messages()`). `ZenohWorldLink` carries bytes to robot processes; `InprocLink` hands them to
controllers in this process, as bytes (`wire=True`) or, since decode(encode(m)) == m exactly, as the message
objects themselves (faster, for sweeps). The tests check that all three give bit-identical trajectories.

What the zenoh link sends and accepts is its `codec`'s business: `TxCodec` (bus_schema's Rx out, validated
Tx back) for every run; `swarmsplit bench` gives it opaque messages to measure the bare bus.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Any, Protocol

from swarmsplit.bus_schema.keys import Keys
from swarmsplit.bus_schema.messages import Control, SchemaError, Tx, View, decode_tx, decode_view, encode

SILENT_AFTER = 3  # consecutive missed replies after which a live robot is no longer waited for
LATE = object()  # what a codec's accept() returns for a valid reply to an earlier tick


@dataclass(slots=True)
class LinkStats:
    rejected: int = 0  # undecodable, spoofed (id does not match the key) or otherwise invalid
    late: int = 0  # valid replies for a tick that is already over
    rx_bytes: int = 0  # bytes sent to the robots (wire transports only)
    tx_bytes: int = 0  # bytes of the replies accepted


class RxOfTick(Protocol):
    """A tick's Rx for every robot: `bus_schema.rx_batch.RxBatch` or `RxMessages`."""

    tick: int

    def encode(self) -> dict[int, bytes]: ...

    def messages(self) -> dict[int, Any]: ...


class WorldLink(Protocol):
    stats: LinkStats
    events: list[dict[str, Any]]  # robots joining and leaving, with the tick
    views: deque[View]  # the robots' Views, when asked for (the recording takes them)

    def exchange(self, tick: int, rx: RxOfTick, timeout_s: float) -> dict[int, Any]: ...

    def close(self, reason: str = "") -> None: ...


class Codec(Protocol):
    """What a zenoh link puts on the bus and accepts back: `accept` gives the reply, LATE for a valid reply to an
    earlier tick (counted in stats.late), or None for a message it rejects (counted in stats.rejected)."""

    def encode(self, rx: Any) -> dict[int, bytes]: ...

    def accept(self, data: bytes, key_id: int, tick: int, stats: LinkStats) -> Any | None: ...


class Silence:
    """Lockstep's rule for a robot that is alive but does not answer (docs/architecture.md, "Faults"): after
    `after` consecutive ticks without its reply it is no longer waited for, so that one hung robot stalls the
    run for `after` reply timeouts only; the first reply it sends again, even one too late for its tick, makes
    it awaited from the next tick on. Each change is an event (silent, answering) with its tick."""

    def __init__(self, robots: int, after: int = SILENT_AFTER, events: list[dict[str, Any]] | None = None) -> None:
        self.after = after
        self.misses = [0] * robots
        self.silent: set[int] = set()
        self.events: list[dict[str, Any]] = [] if events is None else events  # appended to, in order

    def awaited(self, alive: set[int]) -> set[int]:
        """The live robots a tick waits for."""
        return alive - self.silent

    def end_tick(self, tick: int, replied: Any) -> None:
        """Count the ticks each robot did not answer; the after-th in a row makes it silent."""
        for r in range(len(self.misses)):
            if r in replied:
                self.misses[r] = 0
                continue
            self.misses[r] += 1
            if self.misses[r] == self.after and r not in self.silent:
                self.silent.add(r)
                self.events.append({"id": r, "event": "silent", "tick": tick})

    def heard(self, robot: int, tick: int) -> None:
        """A valid reply from `robot` (in time or late): a silent robot is awaited again from tick + 1."""
        self.misses[robot] = 0
        if robot in self.silent:
            self.silent.discard(robot)
            self.events.append({"id": robot, "event": "answering", "tick": tick + 1})

    def rejoined(self, robot: int) -> None:
        """Its liveliness token came (again): a new process, awaited from the start."""
        self.misses[robot] = 0
        self.silent.discard(robot)


class TxCodec:
    """bus_schema's messages: each robot's Rx bytes out; a reply counts if it is a valid Tx of this robot (a
    robot may only speak for itself) for this tick."""

    def encode(self, rx: RxOfTick) -> dict[int, bytes]:
        return rx.encode()

    def accept(self, data: bytes, key_id: int, tick: int, stats: LinkStats) -> Tx | None:
        try:
            tx = decode_tx(data)
        except SchemaError:
            stats.rejected += 1
            return None
        if tx.robot_id != key_id:
            stats.rejected += 1
            return None
        if tx.tick != tick:
            stats.late += 1
            return LATE
        stats.tx_bytes += len(data)
        return tx


class InprocLink:
    """Every controller in this process (`handlers[i]` is an `agents.process.Agent`)."""

    def __init__(self, handlers: dict[int, Any], *, wire: bool = True) -> None:
        self.handlers = handlers
        self.wire = wire
        self.stats = LinkStats()
        self.events: list[dict[str, Any]] = []
        self.views: deque[View] = deque()  # the robots' Views that came in, for the recording to take
        self._codec = TxCodec()

    def exchange(self, tick: int, rx: RxOfTick, timeout_s: float) -> dict[int, Tx]:
        replies: dict[int, Tx] = {}
        if self.wire:
            for rid, data in rx.encode().items():
                self.stats.rx_bytes += len(data)
                handler = self.handlers.get(rid)
                out = handler.handle(data) if handler is not None else None
                tx = self._codec.accept(out, rid, tick, self.stats) if out is not None else None
                if tx is not None and tx is not LATE:
                    replies[rid] = tx
                    self._take_view(handler)
            return replies
        for rid, msg in rx.messages().items():
            handler = self.handlers.get(rid)
            tx = handler.handle_rx(msg) if handler is not None else None
            if tx is not None and tx.robot_id == rid and tx.tick == tick:
                replies[rid] = tx
                self._take_view(handler)
        return replies

    def _take_view(self, handler: Any) -> None:
        view = handler.take_view() if hasattr(handler, "take_view") else None
        if view is not None:
            self.views.append(view)

    def close(self, reason: str = "") -> None:
        pass


class ZenohWorldLink:
    """The world's side of the bus: publishes rx/<i>, collects tx/<i>, tracks liveliness.

    `bus` is a `runtime.zenoh_session.Declared`: everything declared here is undeclared with it."""

    def __init__(self, bus: Any, keys: Keys, robots: int, *, codec: Codec | None = None) -> None:
        import zenoh

        self._zenoh = zenoh
        self.keys = keys
        self.robots = robots
        self.codec = codec or TxCodec()
        self.stats = LinkStats()
        self.alive: set[int] = set()
        self.events: list[dict[str, Any]] = []  # robots joining, leaving, going silent and answering again
        self.views: deque[View] = deque()  # the robots' Views that came in (on zenoh's threads), for the recording
        self.silence = Silence(robots, events=self.events)
        self._cond = threading.Condition()
        self._tick = -1
        self._last_tick = -1
        self._replies: dict[int, Any] = {}
        self._pending: set[int] = set()  # awaited robots that have not answered this tick
        self._pubs = [bus.publisher(keys.rx(i)) for i in range(robots)]
        self._control = bus.publisher(keys.control)
        # one subscriber per robot key (not a wildcard): access control can then grant robot i its own key only,
        # and the key's robot id is bound to its callback instead of parsed from every sample
        for i in range(robots):
            bus.subscriber(keys.tx(i), self._tx_handler(i))
            bus.subscriber(keys.view(i), self._view_handler(i))
        bus.watch_liveliness(keys.alive_robots, self._on_alive, history=True)
        bus.token(keys.world_token(robots))

    # callbacks run on zenoh's threads
    def _tx_handler(self, key_id: int) -> Any:
        def on_tx(sample: Any) -> None:
            data = sample.payload.to_bytes()
            with self._cond:
                reply = self.codec.accept(data, key_id, self._tick, self.stats)
                if reply is None:
                    return
                if reply is LATE:  # it answers again, too late for that tick: awaited from the next on
                    self.silence.heard(key_id, max(self._tick, self._last_tick))
                    return
                self.silence.heard(key_id, self._tick)
                self._replies[key_id] = reply
                self._pending.discard(key_id)
                if not self._pending:
                    self._cond.notify_all()

        return on_tx

    def _view_handler(self, key_id: int) -> Any:
        def on_view(sample: Any) -> None:
            try:
                view = decode_view(sample.payload.to_bytes())
            except SchemaError:
                self.stats.rejected += 1
                return
            if view.robot_id == key_id:  # a robot speaks only for itself
                self.views.append(view)  # a deque: appended here, taken by the recorder between ticks
            else:
                self.stats.rejected += 1

        return on_view

    def _on_alive(self, sample: Any) -> None:
        rid = self.keys.robot_id_of(str(sample.key_expr))
        if rid is None or not 0 <= rid < self.robots:
            return
        with self._cond:
            left = sample.kind == self._zenoh.SampleKind.DELETE
            if left:
                self.alive.discard(rid)
            else:
                self.alive.add(rid)
                self.silence.rejoined(rid)
            self.events.append({"id": rid, "event": "left" if left else "joined", "tick": self._last_tick + 1})
            if self._tick >= 0:
                self._pending = self._awaited() - self._replies.keys()
            self._cond.notify_all()

    def _awaited(self) -> set[int]:
        """Live robots that have not gone silent (a silent one is awaited again once it answers)."""
        return self.silence.awaited(self.alive)

    def wait_for_robots(self, timeout_s: float, should_stop: Any = None) -> list[int]:
        """Wait until every robot's liveliness token is seen; returns the ids still missing."""
        deadline = time.monotonic() + timeout_s
        want = set(range(self.robots))
        with self._cond:
            while not want.issubset(self.alive):
                left = deadline - time.monotonic()
                if left <= 0 or (should_stop is not None and should_stop()):
                    break
                self._cond.wait(min(left, 0.1))
            return sorted(want - self.alive)

    def exchange(self, tick: int, rx: Any, timeout_s: float) -> dict[int, Any]:
        data_by_id = self.codec.encode(rx)
        with self._cond:
            self._tick = tick
            self._replies = {}
            self._pending = self._awaited()
        for rid, data in data_by_id.items():
            self._pubs[rid].put(data)
            self.stats.rx_bytes += len(data)
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while self._pending:
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                self._cond.wait(left)
            replies = self._replies
            self._replies = {}
            self._tick = -1
            self._last_tick = tick
            self.silence.end_tick(tick, replies)
        return replies

    def announce_end(self, reason: str = "") -> None:
        """Tell every process of the run that it is over (they exit on it)."""
        self._control.put(encode(Control(cmd="end", reason=reason)))
        time.sleep(0.2)  # let it leave before the world's token goes: robots then exit on "end", not on loss

    def close(self, reason: str = "") -> None:
        """Nothing of its own to release: the bus it declared on undeclares everything."""
