"""The lockstep loop and what a finished run leaves behind (`summary.json`, `trajectory.npz`).

Lockstep is deterministic: the world publishes tick k to every robot, waits for their tick-k replies
(or a timeout), then integrates. Same seed, same run, whatever the process scheduling.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bus_schema.messages import SCHEMA_VERSION
from bus_schema.toml_schema import to_dict
from world.links import WorldLink
from world.metrics import evaluate_split, geometry_at, recruitment
from world.sim import World

SUMMARY_SCHEMA = "swarmsplit.summary/1"


@dataclass(slots=True)
class Outcome:
    completed: bool
    reason: str
    wall_s: float
    ticks: int
    extra: dict[str, Any] = field(default_factory=dict)


def run_lockstep(
    world: World,
    link: WorldLink,
    *,
    on_tick: Callable[[World], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> Outcome:
    """Run the world to its end (or until `should_stop()`); `on_tick` sees each new state."""
    timeout = world.scenario.lockstep.reply_timeout_s
    start = time.perf_counter()
    while not world.done:
        if should_stop is not None and should_stop():
            return Outcome(False, "interrupted", time.perf_counter() - start, world.tick)
        rx = world.sense_batch()
        replies = link.exchange(world.tick, rx, timeout)
        world.step(replies)
        if on_tick is not None:
            on_tick(world)
    return Outcome(True, "completed", time.perf_counter() - start, world.tick)


def run_realtime(
    world: World,
    link: WorldLink,
    *,
    on_tick: Callable[[World], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> Outcome:
    """Tick on the wall clock every dt and use the commands that have arrived by then.

    A reply that comes after its tick's deadline is late (counted by the link) and the robot keeps its
    last command, as in lockstep. `extra` of the outcome has the tick-period statistics.
    """
    dt = world.dt
    margin = min(0.002, dt / 10)  # leave time to integrate and record before the next tick
    start = time.perf_counter()
    next_tick = start
    starts = []
    while not world.done:
        if should_stop is not None and should_stop():
            break
        starts.append(time.perf_counter())
        rx = world.sense_batch()
        replies = link.exchange(world.tick, rx, max(0.0, next_tick + dt - margin - time.perf_counter()))
        world.step(replies)
        if on_tick is not None:
            on_tick(world)
        next_tick += dt
        pause = next_tick - time.perf_counter()
        if pause > 0:
            time.sleep(pause)
    wall = time.perf_counter() - start
    periods = np.diff(np.asarray(starts))
    err = np.abs(periods - dt) * 1000.0 if len(periods) else np.zeros(1)
    extra = {
        "tick_period_error_p50_ms": float(np.percentile(err, 50)),
        "tick_period_error_p99_ms": float(np.percentile(err, 99)),
        "tick_period_error_max_ms": float(err.max()),
    }
    done = world.done
    return Outcome(done, "completed" if done else "interrupted", wall, world.tick, extra)


def build_summary(
    world: World,
    outcome: Outcome,
    *,
    preset: str,
    link: WorldLink,
    agents: list[dict[str, int]],
    mode: str = "lockstep",
    transport: str = "zenoh",
    events: list[dict[str, Any]] | None = None,
) -> dict[str, Any]:
    """Everything `summary.json` reports; the metrics come from true state only."""
    sc = world.scenario
    k = world.tick
    events = list(link.events if events is None else events)
    report = evaluate_split(
        labels=world.history_labels[: k + 1],
        theta=world.history_pose[: k + 1, :, 2],
        omega=world.history_omega[:k],
        dt=world.dt,
        t_on=sc.stimulus.t_on,
        stimulated=world.stimulated,
        directions=len(sc.stimulus.vectors),
    )
    sim_s = k * world.dt
    wall = max(outcome.wall_s, 1e-9)
    comms = world.channel.counters.as_dict(in_flight=world.channel.in_flight)
    return {
        "schema": SUMMARY_SCHEMA,
        "bus_schema_version": SCHEMA_VERSION,
        "completed": outcome.completed,
        "reason": outcome.reason,
        "scenario": sc.name,
        "seed": sc.run.seed,
        "robots": world.n,
        "preset": preset,
        "duration_s": sim_s,
        "duration_requested_s": sc.run.duration_s,
        "dt": world.dt,
        "ticks": k,
        "mode": mode,
        "transport": transport,
        "agents": agents,
        "stimulated": world.stimulated,
        "stimulus_window": {
            "t_on": sc.stimulus.t_on,
            "t_off": sc.stimulus.t_off,
            "vectors": sc.stimulus.vectors,
            "frame": sc.stimulus.frame,
            "world_vectors": world.stimulus_vectors.tolist(),
        },
        **report.as_dict(),
        **recruitment(world.history_partner[:k], world.dt, sc.stimulus.t_on, sc.stimulus.t_off, world.stimulated),
        **geometry_at(world.history_pose[: k + 1], world.dt, sc.stimulus.t_on, world.stimulated),
        "comms": comms,
        "channel": {**to_dict(sc.channel), "mean_loss": sc.channel.mean_loss},
        "missed_commands": world.counters.missed_commands,
        "missed_by_robot": {str(r): n for r, n in world.counters.missed_by_robot.items() if n},
        "watchdog_stops": world.counters.watchdog_stops,
        "robot_events": events,
        "robots_lost": robots_lost(events),
        "rejected_messages": link.stats.rejected,
        "late_replies": link.stats.late,
        "collisions": world.counters.collisions,
        "contact_ticks": world.counters.contact_ticks,
        "wall_s": outcome.wall_s,
        "ticks_per_s": k / wall,
        "realtime_factor": sim_s / wall,
        **outcome.extra,
    }


def write_outputs(out_dir: Path, world: World, summary: dict[str, Any]) -> None:
    """`summary.json` and `trajectory.npz` (true poses, angular velocities, groups, partners)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    k = world.tick
    np.savez_compressed(
        out_dir / "trajectory.npz",
        t=np.arange(k + 1) * world.dt,
        pose=world.history_pose[: k + 1],
        omega=world.history_omega[:k],
        labels=world.history_labels[: k + 1],
        partner=world.history_partner[:k],
    )
    tmp = out_dir / "summary.json.tmp"
    tmp.write_text(json.dumps(summary, indent=2, sort_keys=False) + "\n")
    tmp.replace(out_dir / "summary.json")


def robots_lost(events: list[dict[str, Any]]) -> list[int]:
    """Robots whose last liveliness event is a departure: gone at the end of the run."""
    last: dict[int, str] = {}
    for e in events:
        last[e["id"]] = e["event"]
    return sorted(r for r, ev in last.items() if ev == "left")
