"""The study's fast path as a link of the world (world/links.py: WorldLink): every robot's controller stepped
together in one compiled loop (agents/batched.py: BatchedControllers), each tick's RxBatch answered with every
robot's Tx, in this process."""

from __future__ import annotations

from collections import deque
from typing import Any

from swarmsplit.agents.batched import BatchedControllers
from swarmsplit.agents.config import ControllerConfig
from swarmsplit.bus_schema.rx_batch import TxBatch
from swarmsplit.world.links import LinkStats


class BatchedLink:
    """A WorldLink whose robots are a BatchedControllers: no bus, no robot objects, nothing lost."""

    def __init__(self, n: int, config: ControllerConfig, *, pairing: bool = True) -> None:
        self.swarm = BatchedControllers(n, config, pairing=pairing)
        self.stats = LinkStats()
        self.events: list[dict[str, Any]] = []
        self.views: deque[Any] = deque()

    def exchange(self, tick: int, rx: Any, timeout_s: float) -> TxBatch:
        """Every robot's Tx of this tick, as columns, from the tick's RxBatch (and the Views it asked for)."""
        tx = self.swarm.step(tick, rx)
        if self.swarm.views is not None:
            self.views.append(self.swarm.views)
        return tx

    def close(self, reason: str = "") -> None:
        pass
