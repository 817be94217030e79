"""How the world reaches its robots: one small interface, two transports.

`exchange(tick, rx, timeout)` sends every robot its tick-k Rx and returns the valid tick-k Tx replies
that came back in time. `ZenohWorldLink` encodes them (bus_schema) and carries the bytes to robot
processes; `InprocLink` hands them to controllers in this process, as bytes (`wire=True`) or, since
decode(encode(m)) == m exactly, as the message objects themselves (faster, for sweeps). The tests
check that all three give bit-identical trajectories.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, Union

from bus_schema.keys import Keys
from bus_schema.messages import Control, Rx, SchemaError, Tx, decode_tx, encode, encode_all

if TYPE_CHECKING:
    from world.sim import RxBatch

RxOfTick = Union["RxBatch", dict[int, Rx]]  # what a link sends: the world's arrays, or messages built by hand


def _wire_bytes(rx: RxOfTick) -> dict[int, bytes]:
    return encode_all(rx) if isinstance(rx, dict) else rx.encode()


def _messages(rx: RxOfTick) -> dict[int, Rx]:
    return rx if isinstance(rx, dict) else rx.to_rx()


@dataclass(slots=True)
class LinkStats:
    rejected: int = 0  # undecodable, spoofed (id does not match the key) or otherwise invalid
    late: int = 0  # valid replies for a tick that is already over


SILENT_AFTER = 3  # consecutive missed replies after which a live robot is no longer waited for


class WorldLink(Protocol):
    stats: LinkStats
    events: list[dict[str, Any]]  # robots joining and leaving, with the tick

    def exchange(self, tick: int, rx: RxOfTick, timeout_s: float) -> dict[int, Tx]: ...

    def close(self, reason: str = "") -> None: ...


class InprocLink:
    """Every controller in this process (`handlers[i]` is an `agents.process.Agent`)."""

    def __init__(self, handlers: dict[int, Any], *, wire: bool = True) -> None:
        self.handlers = handlers
        self.wire = wire
        self.stats = LinkStats()
        self.events: list[dict[str, Any]] = []

    def exchange(self, tick: int, rx: RxOfTick, timeout_s: float) -> dict[int, Tx]:
        replies: dict[int, Tx] = {}
        if self.wire:
            for rid, data in _wire_bytes(rx).items():
                handler = self.handlers.get(rid)
                out = handler.handle(data) if handler is not None else None
                tx = _accept(out, rid, tick, self.stats) if out is not None else None
                if tx is not None:
                    replies[rid] = tx
            return replies
        for rid, msg in _messages(rx).items():
            handler = self.handlers.get(rid)
            tx = handler.handle_rx(msg) if handler is not None else None
            if tx is not None and tx.robot_id == rid and tx.tick == tick:
                replies[rid] = tx
        return replies

    def close(self, reason: str = "") -> None:
        pass


def _accept(data: bytes, key_id: int | None, tick: int, stats: LinkStats) -> Tx | None:
    try:
        tx = decode_tx(data)
    except SchemaError:
        stats.rejected += 1
        return None
    if key_id is None or tx.robot_id != key_id:
        stats.rejected += 1  # a robot may only speak for itself
        return None
    if tx.tick != tick:
        stats.late += 1
        return None
    return tx


class ZenohWorldLink:
    """The world's side of the bus: publishes rx/<i>, collects tx/<i>, tracks liveliness."""

    def __init__(self, session: Any, keys: Keys, robots: int, *, on_tx: Any = None) -> None:
        """`on_tx` replaces the reply handler (the bench's floor counts opaque replies instead)."""
        import zenoh

        self._zenoh = zenoh
        self.session = session
        self.keys = keys
        self.robots = robots
        self.stats = LinkStats()
        self.alive: set[int] = set()
        self.events: list[dict[str, Any]] = []
        self._misses = [0] * robots
        self._cond = threading.Condition()
        self._tick = -1
        self._last_tick = -1
        self._replies: dict[int, Tx] = {}
        self._pending: set[int] = set()  # awaited robots that have not answered this tick
        self._pubs = [session.declare_publisher(keys.rx(i)) for i in range(robots)]
        self._control = session.declare_publisher(keys.control)
        # one subscriber per robot key (not a wildcard): access control can then grant robot i its own key only,
        # and the key's robot id is bound to its callback instead of parsed from every sample
        self._subs = [session.declare_subscriber(keys.tx(i), on_tx or self._tx_handler(i)) for i in range(robots)]
        self._live_sub = session.liveliness().declare_subscriber(keys.alive_robots, self._on_alive, history=True)
        self._token = session.liveliness().declare_token(keys.alive_world)

    # callbacks run on zenoh's threads
    def _tx_handler(self, key_id: int) -> Any:
        def on_tx(sample: Any) -> None:
            data = sample.payload.to_bytes()
            with self._cond:
                tx = _accept(data, key_id, self._tick, self.stats)
                if tx is None:
                    return
                self._replies[key_id] = tx
                self._pending.discard(key_id)
                if not self._pending:
                    self._cond.notify_all()

        return on_tx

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
                self._misses[rid] = 0
            self.events.append({"id": rid, "event": "left" if left else "joined", "tick": self._last_tick + 1})
            if self._tick >= 0:
                self._pending = self._awaited() - self._replies.keys()
            self._cond.notify_all()

    def _awaited(self) -> set[int]:
        """Live robots that have not gone silent (a silent one is awaited again once it answers)."""
        return {r for r in self.alive if self._misses[r] < SILENT_AFTER}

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

    def exchange(self, tick: int, rx: RxOfTick, timeout_s: float) -> dict[int, Tx]:
        data_by_id = _wire_bytes(rx)
        with self._cond:
            self._tick = tick
            self._replies = {}
            self._pending = self._awaited()
        for rid, data in data_by_id.items():
            self._pubs[rid].put(data)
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
            for r in range(self.robots):
                self._misses[r] = 0 if r in replies else self._misses[r] + 1
        return replies

    def announce_end(self, reason: str = "") -> None:
        """Tell every process of the run that it is over (they exit on it)."""
        self._control.put(encode(Control(cmd="end", reason=reason)))
        time.sleep(0.2)  # let it leave before the world's token goes: robots then exit on "end", not on loss

    def close(self, reason: str = "") -> None:
        """Undeclare everything this link declared (the session stays open for its owner to close)."""
        for d in (self._token, self._live_sub, *self._subs, self._control, *self._pubs):
            try:
                d.undeclare()
            except Exception:
                pass


class FloorLink:
    """The bare bus, for `swarmsplit bench`: opaque messages of given sizes, tagged with the tick, not decoded.

    Agents run with `--echo-bytes N` and answer each message at once with its 8-byte tick tag and N - 8
    bytes of padding: what remains is the cost of one world -> agents -> world exchange.
    """

    def __init__(self, session: Any, keys: Keys, robots: int) -> None:
        self._count = 0
        self._tick = -1
        self.inner = ZenohWorldLink(session, keys, robots, on_tx=self._on_tx)
        self.stats = self.inner.stats

    def _on_tx(self, sample: Any) -> None:
        tag = int.from_bytes(sample.payload.to_bytes()[:8], "little")
        with self.inner._cond:
            if tag == self._tick:
                self._count += 1
                if self._count >= len(self.inner.alive):
                    self.inner._cond.notify_all()

    def exchange_opaque(self, tick: int, size: int, timeout_s: float) -> int:
        """Send every robot `size` bytes tagged with `tick`; returns how many answered in time."""
        with self.inner._cond:
            self._tick, self._count = tick, 0
        msg = tick.to_bytes(8, "little") + bytes(max(0, size - 8))
        for pub in self.inner._pubs:
            pub.put(msg)
        deadline = time.monotonic() + timeout_s
        with self.inner._cond:
            while self._count < len(self.inner.alive):
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                self.inner._cond.wait(left)
            return self._count
