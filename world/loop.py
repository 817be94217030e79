"""The world loop: one tick after another, on one of two clocks. `swarmsplit run`, `world` and `bench` and the
developer profilers all run it.

    tick k:  rx = world.sense_batch()          the board model and the channel, from the poses at tick k
             replies = link.exchange(k, rx, t)  every robot's Rx out, its tick-k reply back (or the timeout)
             world.step(replies)               apply the commands (watchdog for missing ones), integrate
             observers(world)                  recording, progress, measurements: outputs, never control

`Lockstep` waits for every reply up to `lockstep.reply_timeout_s`: the same seed gives the same run whatever
the scheduling. `Realtime` ticks on the wall clock every dt and uses the replies that came before the tick's
deadline; a late reply leaves the robot on its last command (the watchdog as in lockstep).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from swarmsplit.world.links import WorldLink


class Stepped(Protocol):
    """What the loop drives: `world.sim.World`, or a stand-in with the same four members (the bench's floor)."""

    tick: int
    dt: float

    @property
    def done(self) -> bool: ...

    def sense_batch(self) -> Any: ...

    def step(self, replies: dict[int, Any]) -> None: ...


@dataclass(slots=True)
class Outcome:
    completed: bool
    reason: str
    wall_s: float
    ticks: int
    extra: dict[str, Any] = field(default_factory=dict)


class Lockstep:
    """Wait for every live robot's reply, or `reply_timeout_s`."""

    name = "lockstep"

    def __init__(self, reply_timeout_s: float) -> None:
        self.reply_timeout_s = reply_timeout_s
        self._walls: list[float] = []
        self._start = 0.0

    def begin(self) -> None:
        self._walls = []

    def begin_tick(self) -> None:
        self._start = time.perf_counter()

    def reply_timeout(self) -> float:
        return self.reply_timeout_s

    def end_tick(self) -> None:
        self._walls.append(time.perf_counter() - self._start)

    def report(self) -> dict[str, Any]:
        """The wall time of a tick, p50 and max in ms: a stalled bus shows as a long tick (docs/operations.md)."""
        walls = np.asarray(self._walls) * 1000.0 if self._walls else np.zeros(1)
        return {"tick_wall_p50_ms": float(np.percentile(walls, 50)), "tick_wall_max_ms": float(walls.max())}


class Realtime:
    """Tick every dt of wall time; wait for replies until dt minus a margin (time to integrate and record)."""

    name = "realtime"

    def __init__(self, dt: float) -> None:
        self.dt = dt
        self.margin = min(0.002, dt / 10)
        self._next = 0.0
        self._starts: list[float] = []

    def begin(self) -> None:
        self._next = time.perf_counter()
        self._starts = []

    def begin_tick(self) -> None:
        self._starts.append(time.perf_counter())

    def reply_timeout(self) -> float:
        return max(0.0, self._next + self.dt - self.margin - time.perf_counter())

    def end_tick(self) -> None:
        self._next += self.dt
        pause = self._next - time.perf_counter()
        if pause > 0:
            time.sleep(pause)

    def report(self) -> dict[str, Any]:
        """The absolute error of each tick period from dt: p50, p99 and max, in ms."""
        periods = np.diff(np.asarray(self._starts))
        err = np.abs(periods - self.dt) * 1000.0 if len(periods) else np.zeros(1)
        return {
            "tick_period_error_p50_ms": float(np.percentile(err, 50)),
            "tick_period_error_p99_ms": float(np.percentile(err, 99)),
            "tick_period_error_max_ms": float(err.max()),
        }


Clock = Lockstep | Realtime


def clock_for(mode: str, *, dt: float, reply_timeout_s: float) -> Clock:
    if mode == "lockstep":
        return Lockstep(reply_timeout_s)
    if mode == "realtime":
        return Realtime(dt)
    raise ValueError(f"mode {mode!r}: expected lockstep or realtime")


@dataclass(slots=True)
class PhaseTimes:
    """Wall time of each phase of every tick, in seconds (for the bench and the profilers)."""

    sense: list[float] = field(default_factory=list)
    exchange: list[float] = field(default_factory=list)
    step: list[float] = field(default_factory=list)


def run(
    world: Stepped,
    link: WorldLink,
    clock: Clock,
    *,
    observers: Iterable[Callable[[Any], None]] = (),
    should_stop: Callable[[], bool] | None = None,
    phases: PhaseTimes | None = None,
) -> Outcome:
    """Run the world to its end, or until `should_stop()`; each observer sees every new state."""
    observers = list(observers)
    now = time.perf_counter
    clock.begin()
    start = now()
    while not world.done:
        if should_stop is not None and should_stop():
            break
        clock.begin_tick()
        t0 = now()
        rx = world.sense_batch()
        t1 = now()
        replies = link.exchange(world.tick, rx, clock.reply_timeout())
        t2 = now()
        world.step(replies)
        if phases is not None:
            phases.sense.append(t1 - t0)
            phases.exchange.append(t2 - t1)
            phases.step.append(now() - t2)
        for observe in observers:
            observe(world)
        clock.end_tick()
    wall = now() - start
    done = world.done
    return Outcome(done, "completed" if done else "interrupted", wall, world.tick, clock.report())
