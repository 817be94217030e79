"""The radio channel between range-and-bearing boards: loss, latency and jitter.

Every packet is measured by the receiving board at the tick it is sent and delivered, whole
(measurement and payload), `delay` ticks later, where delay = round((latency + jitter * N(0, 1)) / dt),
clipped at 0. With jitter, packets may be reordered; each carries its measurement tick so that a
receiver can keep the newest. All randomness comes from the generator handed in (the run seed).
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(slots=True)
class ChannelCounters:
    sent: int = 0
    delivered: int = 0
    dropped: int = 0

    def as_dict(self, in_flight: int = 0) -> dict[str, int]:
        return {"sent": self.sent, "delivered": self.delivered, "dropped": self.dropped, "in_flight": in_flight}


@dataclass(slots=True)
class Channel:
    """Bernoulli loss and delay per packet; packets are opaque to it."""

    loss: float
    latency_ms: float
    jitter_ms: float
    dt: float
    rng: np.random.Generator
    counters: ChannelCounters = field(default_factory=ChannelCounters)
    _queue: dict[int, list[tuple[int, Any]]] = field(default_factory=lambda: defaultdict(list))

    def send(self, tick: int, receivers: np.ndarray, packets: list[Any]) -> None:
        """Queue packets sent at `tick`; receivers[n] is the robot that gets packets[n]."""
        m = len(packets)
        if m == 0:
            return
        self.counters.sent += m
        keep = self.rng.random(m) >= self.loss if self.loss > 0.0 else np.ones(m, dtype=bool)
        self.counters.dropped += int(m - keep.sum())
        delay_ms = np.full(m, self.latency_ms)
        if self.jitter_ms > 0.0:
            delay_ms = delay_ms + self.jitter_ms * self.rng.standard_normal(m)
        delay = np.maximum(np.rint(delay_ms / (1000.0 * self.dt)), 0).astype(np.int64)
        for n in np.flatnonzero(keep).tolist():
            self._queue[tick + int(delay[n])].append((int(receivers[n]), packets[n]))

    def deliver(self, tick: int) -> dict[int, list[Any]]:
        """Packets that arrive at `tick`, by receiver."""
        out: dict[int, list[Any]] = defaultdict(list)
        for receiver, pk in self._queue.pop(tick, ()):
            out[receiver].append(pk)
            self.counters.delivered += 1
        return out

    @property
    def in_flight(self) -> int:
        return sum(len(v) for v in self._queue.values())
