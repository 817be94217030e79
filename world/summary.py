"""What a finished (or interrupted) run leaves behind: `summary.json` and `trajectory.npz`, built in one place.

Every metric comes from the world's true state (world/metrics.py); the rest says how the run was made.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bus_schema.messages import SCHEMA_VERSION
from support.typed_toml import to_dict
from world.links import LinkStats
from world.loop import Outcome
from world.metrics import evaluate_split, geometry_at, recruitment
from world.sim import World

SUMMARY_SCHEMA = "swarmsplit.summary/1"


@dataclass(frozen=True, slots=True)
class RunInfo:
    """What a run was asked to be, beside what the world measured: who ran it and how."""

    run_id: str
    preset: str
    controller: str  # module:Class (agents/interface.py)
    controller_config: dict[str, Any]  # the preset as validated, overrides applied
    scenario_config: dict[str, Any] = field(default_factory=dict)  # the scenario as validated, overrides applied
    provenance: dict[str, Any] = field(default_factory=dict)  # versions, commit, command line
    controller_overrides: dict[str, Any] = field(default_factory=dict)
    transport: str = "zenoh"
    mode: str = "lockstep"
    record: bool = True
    tags: dict[str, Any] = field(default_factory=dict)  # added to the summary as they are (a sweep's cell)


def build_summary(
    world: World,
    outcome: Outcome,
    info: RunInfo,
    *,
    stats: LinkStats,
    events: list[dict[str, Any]],
    agents: list[dict[str, Any]],
) -> dict[str, Any]:
    """Everything `summary.json` reports; the metrics come from true state only."""
    sc = world.scenario
    k = world.tick
    report = evaluate_split(
        labels=world.history_labels[: k + 1],
        pose=world.history_pose[: k + 1],
        omega=world.history_omega[:k],
        dt=world.dt,
        t_on=sc.stimulus.t_on,
        t_off=sc.stimulus.t_off,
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
        "preset": info.preset,
        "controller": info.controller,
        "duration_s": sim_s,
        "duration_requested_s": sc.run.duration_s,
        "dt": world.dt,
        "ticks": k,
        "mode": info.mode,
        "transport": info.transport,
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
        "rejected_messages": stats.rejected,
        "late_replies": stats.late,
        "bus_bytes": {"rx": stats.rx_bytes, "tx": stats.tx_bytes},
        "unranged_packets": world.counters.unranged,
        "warnings": sc.warnings(),
        "collisions": world.counters.collisions,
        "contact_ticks": world.counters.contact_ticks,
        "wall_s": outcome.wall_s,
        "ticks_per_s": k / wall,
        "realtime_factor": sim_s / wall,
        **outcome.extra,
        "run_id": info.run_id,
        "controller_config": info.controller_config,
        "scenario_config": info.scenario_config,
        "provenance": info.provenance,
        "controller_overrides": info.controller_overrides,
        "outputs": {
            "summary": "summary.json",
            "trajectory": "trajectory.npz",
            "recording": "run.rrd" if info.record else None,
        },
        **info.tags,
    }


def write_outputs(out_dir: Path, world: World, summary: dict[str, Any], *, trajectory: bool = True) -> None:
    """`summary.json` and (unless asked not to) `trajectory.npz`: true poses, angular velocities, groups and
    partners per tick."""
    out_dir.mkdir(parents=True, exist_ok=True)
    k = world.tick
    if trajectory:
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
        if e["event"] in ("joined", "left"):
            last[e["id"]] = e["event"]
    return sorted(r for r, ev in last.items() if ev == "left")
