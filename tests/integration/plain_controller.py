"""A controller from outside the package, to show that the robot process runs any class meeting
agents/interface.py: every robot drives straight ahead at half speed and says nothing of interest."""

from __future__ import annotations

from dataclasses import dataclass

from bus_schema.messages import Payload, Rx, Tx


@dataclass(frozen=True, slots=True)
class StraightConfig:
    """Its own preset shape, validated like any preset: a preset file for it holds `rpm` (and a name)."""

    name: str = "straight"
    description: str = ""
    rpm: float = 30.0


class StraightAhead:
    Config = StraightConfig

    def __init__(self, robot_id: int, config: StraightConfig) -> None:
        self.robot_id, self.config = robot_id, config

    def reset(self) -> None:
        pass

    def step(self, rx: Rx) -> Tx:
        return Tx(self.robot_id, rx.tick, self.config.rpm, self.config.rpm, Payload())
