"""The radio channel between range-and-bearing boards: loss, bursts, latency, jitter, receiver cap.

Every packet is measured by the receiving board at the tick it is sent and delivered, whole
(measurement and payload), `delay` ticks later. At its arrival a board's packets of the tick go, in this order,
through collisions with each other, the board's cap and the loss model: the real board's order (the ARGoS
e-puck plugin counts its packets before it draws their loss; docs/robustness.md, "The real E-puck"). All
randomness comes from the draws handed in (the run seed). The models, each a field of the scenario's
`[channel]` table:

- loss `bernoulli`: each packet is lost with probability `loss`, independently.
- loss `gilbert_elliott`: each directed link (sender, receiver) is a two-state Markov chain that
  steps once per packet that reaches its receiver's loss stage: good -> bad with `ge_p_gb`, bad -> good
  with `ge_p_bg`; a packet is lost with `ge_loss_good` in the good state and `ge_loss_bad` in the bad one.
  The stationary loss is pi_b * loss_bad + (1 - pi_b) * loss_good with pi_b = p_gb / (p_gb + p_bg); bad runs
  last 1 / p_bg packets on average (Gilbert 1960, Elliott 1963).
- delay = round((latency_ms + jitter) / dt) ticks, clipped at 0, with jitter drawn from `jitter`
  (`normal`: N(0, jitter_ms^2); `exponential`: Exp(mean jitter_ms); `uniform`: U(-jitter_ms, jitter_ms)).
  With `reorder = false` a link never delivers a packet before one sent earlier on it (FIFO);
  with `reorder = true` jitter may reorder packets, and receivers keep the newest by measurement tick.
- `loss_at_range` (with `bernoulli`): loss grows with distance, p(d) = loss + (loss_at_range - loss) (d / R)^k
  with k = `loss_exponent`, d the true centre distance when sent and R the board's range.
- `collision_per_packet`: loss with load: a packet that arrives at a board with m others in the same tick
  survives with probability (1 - q)^m, independently (frames that overlap in time corrupt each other).
- `rx_cap`: a board decodes at most this many packets per tick; when more arrive in one tick the
  overlapping frames are lost, not separated: a random subset of `rx_cap` survives (0: no cap).
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field

import numpy as np

from swarmsplit.world import kernels
from swarmsplit.world.draws import Draws
from swarmsplit.world.scenario import ChannelSection


@dataclass(slots=True)
class ChannelCounters:
    sent: int = 0
    delivered: int = 0
    dropped: int = 0  # lost on the channel (Bernoulli, Gilbert-Elliott, distance)
    collided: int = 0  # lost at a receiver over its per-tick cap
    collided_load: int = 0  # lost to overlapping frames at a receiver (collision_per_packet)
    out_of_range: int = 0  # measured on delivery, the sender no longer within range

    def as_dict(self, in_flight: int = 0) -> dict[str, int]:
        return {
            "sent": self.sent,
            "delivered": self.delivered,
            "dropped": self.dropped + self.collided + self.collided_load + self.out_of_range,
            "dropped_channel": self.dropped,
            "dropped_cap": self.collided,
            "dropped_collision": self.collided_load,
            "dropped_out_of_range": self.out_of_range,
            "in_flight": in_flight,
        }


@dataclass(slots=True)
class Channel:
    """Loss and delay per packet, on arrays of packets (one record per row, opaque to the channel): the
    scenario's `[channel]` section (`cfg`) applied at control period `dt`, the board's range `range_m` for
    distance-dependent loss."""

    cfg: ChannelSection
    dt: float
    range_m: float  # R of the distance-dependent loss
    rng: Draws
    counters: ChannelCounters = field(default_factory=ChannelCounters)
    # due tick -> chunks of (receivers, records, senders, distances) sent for it
    _queue: dict[int, list[tuple[np.ndarray, ...]]] = field(default_factory=lambda: defaultdict(list))
    _bad: dict[tuple[int, int], bool] = field(default_factory=dict)
    _last_due: dict[tuple[int, int], int] = field(default_factory=dict)

    def _lost(self, senders: np.ndarray, receivers: np.ndarray, distance: np.ndarray | None) -> np.ndarray:
        m = len(receivers)
        if self.cfg.model == "bernoulli":
            if self.cfg.loss_at_range is not None and distance is not None:
                ratio_k = kernels.power_of_ratio(
                    np.ascontiguousarray(distance, dtype=np.float64), self.range_m, self.cfg.loss_exponent
                )
                p = self.cfg.loss + (self.cfg.loss_at_range - self.cfg.loss) * ratio_k
                return self.rng.uniforms(m) < np.clip(p, 0.0, 1.0)
            return self.rng.uniforms(m) < self.cfg.loss if self.cfg.loss > 0.0 else np.zeros(m, dtype=bool)
        if self.cfg.model == "gilbert_elliott":
            u_step, u_loss = self.rng.uniforms(m), self.rng.uniforms(m)
            lost = np.zeros(m, dtype=bool)
            for n, link in enumerate(zip(senders.tolist(), receivers.tolist(), strict=True)):
                bad = self._bad.get(link, False)
                bad = (u_step[n] >= self.cfg.ge_p_bg) if bad else (u_step[n] < self.cfg.ge_p_gb)
                self._bad[link] = bad
                lost[n] = u_loss[n] < (self.cfg.ge_loss_bad if bad else self.cfg.ge_loss_good)
            return lost
        raise ValueError(f"channel.model {self.cfg.model!r}: expected bernoulli or gilbert_elliott")

    def _delays(self, m: int) -> np.ndarray:
        delay_ms = np.full(m, self.cfg.latency_ms)
        if self.cfg.jitter_ms > 0.0:
            if self.cfg.jitter == "normal":
                delay_ms = delay_ms + self.cfg.jitter_ms * self.rng.normals(m)
            elif self.cfg.jitter == "exponential":
                delay_ms = delay_ms + self.rng.exponentials(self.cfg.jitter_ms, m)
            elif self.cfg.jitter == "uniform":
                delay_ms = delay_ms + self.rng.uniforms_in(-self.cfg.jitter_ms, self.cfg.jitter_ms, m)
            else:
                raise ValueError(f"channel.jitter {self.cfg.jitter!r}: expected normal, exponential or uniform")
        return np.maximum(np.rint(delay_ms / (1000.0 * self.dt)), 0).astype(np.int64)

    def send(
        self,
        tick: int,
        senders: np.ndarray,
        receivers: np.ndarray,
        records: np.ndarray,
        distance: np.ndarray | None = None,
    ) -> None:
        """Queue the packets sent at `tick`: record n (any array, one row per packet) goes from senders[n] to
        receivers[n], `distance[n]` apart. The channel only selects and reorders rows; it never looks inside."""
        m = len(records)
        if m == 0:
            return
        self.counters.sent += m
        dist = distance if distance is not None else np.full(m, np.nan)
        if self.cfg.jitter_ms <= 0.0:
            # one delay for every packet: links stay FIFO by themselves, queue the lot in one go
            self._queue[tick + int(self._delays(1)[0])].append((receivers, records, senders, dist))
            return
        due_all = tick + self._delays(m)
        if not self.cfg.reorder:
            due_list = due_all.tolist()
            for n, link in enumerate(zip(senders.tolist(), receivers.tolist(), strict=True)):
                due = max(due_list[n], self._last_due.get(link, due_list[n]))
                self._last_due[link] = due_list[n] = due
            due_all = np.asarray(due_list, dtype=np.int64)
        # one chunk per due tick, packets in their sending order within it
        for due in np.unique(due_all).tolist():
            sel = np.flatnonzero(due_all == due)
            self._queue[due].append((receivers[sel], records[sel], senders[sel], dist[sel]))

    def deliver(self, tick: int) -> tuple[np.ndarray, np.ndarray]:
        """The packets that arrive at `tick`: (receivers, records), in the order they were queued. As the real
        board does it (docs/robustness.md, "The real E-puck"): of the packets that reach a board in a tick,
        overlapping frames corrupt each other (collision_per_packet), at most `rx_cap` are decoded, and each of
        those is then lost or not (the loss model)."""
        chunks = self._queue.pop(tick, None)
        if not chunks:
            return np.empty(0, dtype=np.int64), np.empty(0)
        if len(chunks) == 1:
            receivers, records, senders, dist = chunks[0]
        else:
            receivers, records, senders, dist = (np.concatenate([c[k] for c in chunks]) for k in range(4))
        if self.cfg.collision_per_packet > 0.0 and len(receivers) > 1:
            keep = self._collide(receivers)
            receivers, records, senders, dist = receivers[keep], records[keep], senders[keep], dist[keep]
        if self.cfg.rx_cap > 0 and len(receivers) > self.cfg.rx_cap:
            keep = self._cap(receivers)
            receivers, records, senders, dist = receivers[keep], records[keep], senders[keep], dist[keep]
        lost = self._lost(senders, receivers, None if self.cfg.loss_at_range is None else dist)
        n_lost = int(lost.sum())
        if n_lost:
            self.counters.dropped += n_lost
            receivers, records = receivers[~lost], records[~lost]
        self.counters.delivered += len(receivers)
        return receivers, records

    def _collide(self, receivers: np.ndarray) -> np.ndarray:
        """Which packets survive, each with (1 - q)^m, m the other packets arriving at its board this tick."""
        _, inverse, counts = np.unique(receivers, return_inverse=True, return_counts=True)
        others = counts[inverse] - 1
        # (1 - q)^m by repeated products (accumulate multiplies in order), not the C library's pow
        survive = np.cumprod(np.concatenate([[1.0], np.full(int(others.max()), 1.0 - self.cfg.collision_per_packet)]))
        lost = self.rng.uniforms(len(receivers)) >= survive[others]
        self.counters.collided_load += int(lost.sum())
        return ~lost

    def _cap(self, receivers: np.ndarray) -> np.ndarray:
        """Which packets are kept: a random `rx_cap` of each receiver's, receivers taken in the order they first
        appear."""
        uniq, first, counts = np.unique(receivers, return_index=True, return_counts=True)
        over = counts > self.cfg.rx_cap
        if not over.any():
            return np.ones(len(receivers), dtype=bool)
        keep = np.ones(len(receivers), dtype=bool)
        for r in uniq[over][np.argsort(first[over], kind="stable")].tolist():
            idx = np.flatnonzero(receivers == r)
            chosen = self.rng.subset(len(idx), self.cfg.rx_cap)
            self.counters.collided += len(idx) - self.cfg.rx_cap
            keep[idx] = False
            keep[idx[chosen]] = True
        return keep

    @property
    def in_flight(self) -> int:
        count = 0
        for chunks in self._queue.values():
            for chunk in chunks:
                count += len(chunk[0])
        return count

    def queued(self) -> list[np.ndarray]:
        """The records still in flight, one array per queued chunk."""
        return [chunk[1] for chunks in self._queue.values() for chunk in chunks]
