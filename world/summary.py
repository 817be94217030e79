"""What a finished (or interrupted) run leaves behind: `summary.json` and `trajectory.npz`, built in one place.

Every metric comes from the world's true state (world/metrics.py); the rest says how the run was made.
`RunSummary` is summary.json as a typed record: `build_summary` makes it, `RunSummary.write` writes it and
`read_summary` reads it back; every tool that reads a run's summary goes through it.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from swarmsplit.bus_schema.messages import SCHEMA_VERSION
from swarmsplit.runtime.typed_toml import to_dict

if TYPE_CHECKING:  # reading a summary needs none of the world (sweeps and the API read thousands)
    from swarmsplit.world.links import LinkStats
    from swarmsplit.world.loop import Outcome
    from swarmsplit.world.sim import World

SUMMARY_SCHEMA = "swarmsplit.summary/1"


@dataclass(frozen=True, kw_only=True)
class RunSummary:
    """summary.json: a run's outcome, its measurements and how it was made (the keys of the file, in order)."""

    schema: str = SUMMARY_SCHEMA
    bus_schema_version: int = SCHEMA_VERSION
    completed: bool = False
    reason: str = ""
    scenario: str = ""
    seed: int = 0
    robots: int = 0
    preset: str = ""
    controller: str = ""
    duration_s: float = 0.0
    duration_requested_s: float = 0.0
    dt: float = 0.0
    ticks: int = 0
    mode: str = "lockstep"
    transport: str = "zenoh"
    inproc_path: str | None = None  # inproc: "batched" (agents/batched.py), or each robot's own controller and why
    agents: list[dict[str, Any]] = field(default_factory=list)  # id, pid, exit_code of each robot process
    stimulated: list[int] | None = None
    stimulus_window: dict[str, Any] = field(default_factory=dict)
    # the verdict (world/metrics.py: SplitReport)
    split: bool = False  # the paper's four claims (world/metrics.py: HEADLINE)
    split_strict: bool = False  # and the project's stricter checks (STRICT)
    outcome: str = ""
    split_checks: dict[str, bool] = field(default_factory=dict)
    split_time_s: float | None = None
    polarization_at_stimulus: float | None = None
    groups_at_stimulus: list[list[int]] | None = None
    final_groups: list[list[int]] = field(default_factory=list)
    final_group_polarization: list[float] = field(default_factory=list)
    final_group_headings_deg: list[float] = field(default_factory=list)
    final_polarization: float = 0.0
    mean_abs_omega_final: float = 0.0
    max_robot_abs_omega_final: float = 0.0
    min_group_polarization_window: float | None = None
    min_heading_separation_window_deg: float | None = None
    centroid_separation_m: list[float] | None = None
    heading_separation_at_t_off_deg: float | None = None
    group_radius_m: float | None = None  # the groups' radius: the controller's R (docs/method.md, "Three ranges")
    stable_last_s: float = 0.0
    recruits_before_t_on: list[int] | None = None
    recruits_after_t_on: list[int] | None = None
    recruits_at_t_off: list[int] | None = None
    paired_before_t_on: int | None = None
    flock_heading_at_t_on_deg: float | None = None
    stimulated_separation_m: float | None = None
    # the bus and the channel
    comms: dict[str, int] = field(default_factory=dict)
    channel: dict[str, Any] = field(default_factory=dict)
    missed_commands: int = 0
    missed_by_robot: dict[str, int] = field(default_factory=dict)
    watchdog_stops: int = 0
    robot_events: list[dict[str, Any]] = field(default_factory=list)
    robots_lost: list[int] = field(default_factory=list)
    rejected_messages: int = 0
    late_replies: int = 0
    bus_bytes: dict[str, int] = field(default_factory=dict)
    unranged_packets: int = 0
    warnings: list[str] = field(default_factory=list)
    collisions: int = 0
    contact_ticks: int = 0
    # time
    wall_s: float = 0.0
    ticks_per_s: float = 0.0
    realtime_factor: float = 0.0
    tick_wall_p50_ms: float | None = None  # lockstep
    tick_wall_max_ms: float | None = None
    tick_period_error_p50_ms: float | None = None  # realtime
    tick_period_error_p99_ms: float | None = None
    tick_period_error_max_ms: float | None = None
    # how it was made
    run_id: str = ""
    controller_config: dict[str, Any] = field(default_factory=dict)
    scenario_config: dict[str, Any] = field(default_factory=dict)
    provenance: dict[str, Any] = field(default_factory=dict)
    controller_overrides: dict[str, Any] = field(default_factory=dict)
    outputs: dict[str, Any] = field(default_factory=dict)
    sweep_cell: dict[str, Any] | None = None  # the sweep's cell the run is: its combination, seed and id

    def as_dict(self) -> dict[str, Any]:
        """The file's map (a timing field that does not apply to the run's clock, or no sweep cell, left out)."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        clock = (
            "tick_wall_p50_ms",
            "tick_wall_max_ms",
            "tick_period_error_p50_ms",
            "tick_period_error_p99_ms",
            "tick_period_error_max_ms",
        )
        return {k: v for k, v in out.items() if not ((k in clock or k == "sweep_cell") and v is None)}

    def write(self, out_dir: Path) -> None:
        """OUT/summary.json, replaced whole (a reader never sees half a file)."""
        tmp = Path(out_dir) / "summary.json.tmp"
        tmp.write_text(json.dumps(self.as_dict(), indent=2, sort_keys=False) + "\n")
        tmp.replace(Path(out_dir) / "summary.json")

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RunSummary:
        """A summary from its map; keys this version does not know are dropped (an older or newer file)."""
        from swarmsplit.world.metrics import outcome_named_now

        known = {f.name for f in dataclasses.fields(cls)}
        kept = {k: v for k, v in data.items() if k in known}
        if isinstance(kept.get("outcome"), str):
            kept["outcome"] = outcome_named_now(kept["outcome"])
        return cls(**kept)


def read_summary(path: str | Path) -> RunSummary:
    """A run's summary: `path` is its summary.json or the run's directory. OSError or ValueError when there is no
    readable summary."""
    p = Path(path)
    p = p / "summary.json" if p.is_dir() else p
    data = json.loads(p.read_text())
    if not isinstance(data, dict) or not str(data.get("schema", "")).startswith("swarmsplit.summary/"):
        raise ValueError(f"{p}: not a swarmsplit summary.json")
    return RunSummary.from_dict(data)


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
    inproc_path: str | None = None  # inproc: "batched" (agents/batched.py), or each robot's own controller and why
    mode: str = "lockstep"
    record: bool = True
    sweep_cell: dict[str, Any] | None = None  # the sweep's cell the run is (tools/studies/sweep.py)


def build_summary(
    world: World,
    outcome: Outcome,
    info: RunInfo,
    *,
    stats: LinkStats,
    events: list[dict[str, Any]],
    agents: list[dict[str, Any]],
) -> RunSummary:
    """Everything `summary.json` reports; the metrics come from true state only."""
    from swarmsplit.world.metrics import evaluate_split, geometry_at, recruitment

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
    # as the file has it (lists, not tuples; string keys): the record in memory is the one read back
    return RunSummary.from_dict(
        json.loads(
            json.dumps(
                {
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
                    "group_radius_m": world.group_radius_m,
                    **recruitment(
                        world.history_partner[:k], world.dt, sc.stimulus.t_on, sc.stimulus.t_off, world.stimulated
                    ),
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
                    "sweep_cell": info.sweep_cell,
                }
            )
        )
    )


def write_outputs(out_dir: Path, world: World, summary: RunSummary, *, trajectory: bool = True) -> None:
    """`summary.json` and (unless asked not to) `trajectory.npz`: true poses, angular velocities, groups and
    partners per tick."""
    import numpy as np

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
    summary.write(out_dir)


def robots_lost(events: list[dict[str, Any]]) -> list[int]:
    """Robots whose last liveliness event is a departure: gone at the end of the run."""
    last: dict[int, str] = {}
    for e in events:
        if e["event"] in ("joined", "left"):
            last[e["id"]] = e["event"]
    return sorted(r for r, ev in last.items() if ev == "left")
