"""A controller from outside the package, to show that the robot process runs any class meeting
agents/interface.py: every robot drives straight ahead at half speed and says nothing of interest."""

from __future__ import annotations

from dataclasses import dataclass

from swarmsplit.bus_schema.messages import Payload, Rx, Tx, View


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

    def view(self, tick: int) -> View | None:
        return None  # nothing of interest to record


@dataclass(frozen=True, slots=True)
class SlowConfig:
    """StraightAhead that, every `every` ticks, takes `pause_s` to answer and notes the tick in `log_dir`."""

    name: str = "slow"
    description: str = ""
    rpm: float = 30.0
    every: int = 10
    pause_s: float = 0.3
    log_dir: str = "."


class SlowOnCue(StraightAhead):
    """A robot whose reply comes after the world's reply timeout on cue: each reply it made late is a line of
    `log_dir/late-<id>.txt`, the count the world's `late_replies` and `missed_by_robot` must match."""

    Config = SlowConfig

    def step(self, rx: Rx) -> Tx:
        if rx.tick % self.config.every == self.config.every - 1:
            import time
            from pathlib import Path

            time.sleep(self.config.pause_s)
            with open(Path(self.config.log_dir) / f"late-{self.robot_id}.txt", "a") as log:
                log.write(f"{rx.tick}\n")
        return super().step(rx)
