"""The radio channel between range-and-bearing boards: loss, bursts, latency, jitter, receiver cap.

Every packet is measured by the receiving board at the tick it is sent and delivered, whole
(measurement and payload), `delay` ticks later. All randomness comes from the generator handed in
(the run seed). The models, each a field of the scenario's `[channel]` table:

- loss `bernoulli`: each packet is lost with probability `loss`, independently.
- loss `gilbert_elliott`: each directed link (sender, receiver) is a two-state Markov chain that
  steps once per packet: good -> bad with `ge_p_gb`, bad -> good with `ge_p_bg`; a packet is lost
  with `ge_loss_good` in the good state and `ge_loss_bad` in the bad one. The stationary loss is
  pi_b * loss_bad + (1 - pi_b) * loss_good with pi_b = p_gb / (p_gb + p_bg); bad runs last
  1 / p_bg packets on average (Gilbert 1960, Elliott 1963).
- delay = round((latency_ms + jitter) / dt) ticks, clipped at 0, with jitter drawn from `jitter`
  (`normal`: N(0, jitter_ms^2); `exponential`: Exp(mean jitter_ms); `uniform`: U(-jitter_ms, jitter_ms)).
  With `reorder = false` a link never delivers a packet before one sent earlier on it (FIFO);
  with `reorder = true` jitter may reorder packets, and receivers keep the newest by measurement tick.
- `rx_cap`: a board decodes at most this many packets per tick; when more arrive in one tick the
  overlapping frames are lost, not separated: a random subset of `rx_cap` survives (0: no cap).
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
    dropped: int = 0  # lost on the channel (Bernoulli or Gilbert-Elliott)
    collided: int = 0  # lost at a receiver over its per-tick cap

    def as_dict(self, in_flight: int = 0) -> dict[str, int]:
        return {
            "sent": self.sent,
            "delivered": self.delivered,
            "dropped": self.dropped + self.collided,
            "dropped_channel": self.dropped,
            "dropped_cap": self.collided,
            "in_flight": in_flight,
        }


@dataclass(slots=True)
class Channel:
    """Loss and delay per packet; packets are opaque to it."""

    loss: float
    latency_ms: float
    jitter_ms: float
    dt: float
    rng: np.random.Generator
    model: str = "bernoulli"
    ge_p_gb: float = 0.0
    ge_p_bg: float = 1.0
    ge_loss_good: float = 0.0
    ge_loss_bad: float = 1.0
    jitter: str = "normal"
    reorder: bool = True
    rx_cap: int = 0
    counters: ChannelCounters = field(default_factory=ChannelCounters)
    _queue: dict[int, list[tuple[int, Any]]] = field(default_factory=lambda: defaultdict(list))
    _bad: dict[tuple[int, int], bool] = field(default_factory=dict)
    _last_due: dict[tuple[int, int], int] = field(default_factory=dict)

    def _lost(self, senders: np.ndarray, receivers: np.ndarray) -> np.ndarray:
        m = len(receivers)
        if self.model == "bernoulli":
            return self.rng.random(m) < self.loss if self.loss > 0.0 else np.zeros(m, dtype=bool)
        if self.model == "gilbert_elliott":
            u_step, u_loss = self.rng.random(m), self.rng.random(m)
            lost = np.zeros(m, dtype=bool)
            for n, link in enumerate(zip(senders.tolist(), receivers.tolist(), strict=True)):
                bad = self._bad.get(link, False)
                bad = (u_step[n] >= self.ge_p_bg) if bad else (u_step[n] < self.ge_p_gb)
                self._bad[link] = bad
                lost[n] = u_loss[n] < (self.ge_loss_bad if bad else self.ge_loss_good)
            return lost
        raise ValueError(f"channel.model {self.model!r}: expected bernoulli or gilbert_elliott")

    def _delays(self, m: int) -> np.ndarray:
        delay_ms = np.full(m, self.latency_ms)
        if self.jitter_ms > 0.0:
            if self.jitter == "normal":
                delay_ms = delay_ms + self.jitter_ms * self.rng.standard_normal(m)
            elif self.jitter == "exponential":
                delay_ms = delay_ms + self.rng.exponential(self.jitter_ms, m)
            elif self.jitter == "uniform":
                delay_ms = delay_ms + self.rng.uniform(-self.jitter_ms, self.jitter_ms, m)
            else:
                raise ValueError(f"channel.jitter {self.jitter!r}: expected normal, exponential or uniform")
        return np.maximum(np.rint(delay_ms / (1000.0 * self.dt)), 0).astype(np.int64)

    def send(self, tick: int, senders: np.ndarray, receivers: np.ndarray, packets: list[Any]) -> None:
        """Queue packets sent at `tick`; packet n goes from senders[n] to receivers[n]."""
        m = len(packets)
        if m == 0:
            return
        self.counters.sent += m
        lost = self._lost(senders, receivers)
        self.counters.dropped += int(lost.sum())
        kept = np.flatnonzero(~lost).tolist()
        if self.jitter_ms <= 0.0:
            # one delay for every packet: links stay FIFO by themselves, queue the lot in one go
            due = tick + int(self._delays(1)[0])
            rx_list = receivers.tolist()
            self._queue[due].extend([(rx_list[n], packets[n]) for n in kept])
            return
        delay = self._delays(m)
        for n in kept:
            due = tick + int(delay[n])
            if not self.reorder:
                link = (int(senders[n]), int(receivers[n]))
                due = max(due, self._last_due.get(link, due))
                self._last_due[link] = due
            self._queue[due].append((int(receivers[n]), packets[n]))

    def deliver(self, tick: int) -> dict[int, list[Any]]:
        """Packets that arrive at `tick`, by receiver (at most `rx_cap` each)."""
        out: dict[int, list[Any]] = defaultdict(list)
        for receiver, pk in self._queue.pop(tick, ()):
            out[receiver].append(pk)
        if self.rx_cap > 0:
            for receiver, pks in out.items():
                if len(pks) > self.rx_cap:
                    keep = np.sort(self.rng.choice(len(pks), size=self.rx_cap, replace=False))
                    self.counters.collided += len(pks) - self.rx_cap
                    out[receiver] = [pks[k] for k in keep.tolist()]
        self.counters.delivered += sum(len(v) for v in out.values())
        return out

    @property
    def in_flight(self) -> int:
        return sum(len(v) for v in self._queue.values())
