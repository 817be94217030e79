"""Stage one run: the world in this process, the robots as OS processes (or in this process), the outputs.

Agents are started with `subprocess` (fork + exec, never a bare fork after `zenoh.open`), each in its own
session and process group, so that a terminal's Ctrl-C reaches only this process, which then ends every
child it started, by its process group.
"""

from __future__ import annotations

import signal
import sys
import threading
import uuid
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from swarmsplit.agents.interface import controller_factory, neighbourhood_m
from swarmsplit.bus_schema.keys import Keys
from swarmsplit.runtime.options import defaults_of
from swarmsplit.runtime.processes import Exit
from swarmsplit.runtime.progress import progress
from swarmsplit.runtime.typed_toml import output_dir, to_dict
from swarmsplit.tools.experiment.placement import DaskRobots, LocalRobots
from swarmsplit.tools.experiment.provenance import provenance
from swarmsplit.tools.options import RunOptions
from swarmsplit.world.bus import WorldError, open_world_bus, wait_for_robots
from swarmsplit.world.links import InprocLink, LinkStats, WorldLink
from swarmsplit.world.loop import Outcome, clock_for
from swarmsplit.world.loop import run as run_world
from swarmsplit.world.scenario import Scenario
from swarmsplit.world.sim import World
from swarmsplit.world.summary import RunInfo, RunSummary, build_summary, write_outputs

RUN = defaults_of(RunOptions)


@dataclass(slots=True)
class RunRequest:
    """What the launcher runs: a loaded scenario and the run's options (their defaults RunOptions', tools/options.py,
    the one owner of each), and what studies add (a sweep's cell, a trajectory not kept, messages as bytes)."""

    scenario: Scenario
    preset: str
    out: Path
    controller: str = RUN["controller"]  # module:Class (agents/interface.py)
    controller_overrides: dict[str, Any] = field(default_factory=dict)  # dotted keys of the preset
    record: bool = RUN["record"]
    transport: str = RUN["transport"]  # zenoh or inproc
    mode: str = RUN["mode"]  # lockstep, or realtime: tick on the wall clock
    listen: str | None = RUN["listen"]  # zenoh endpoint of the world; default: a free loopback port
    connect: str | None = RUN["connect"]  # an existing zenoh router (zenohd) to join instead of being the router
    spawn_agents: bool = RUN["spawn_agents"]  # False: `swarmsplit world`, the robots come from elsewhere
    secure: bool = not RUN["insecure"]  # zenoh: per-robot credentials and access control (runtime/security.py)
    credentials_dir: Path | None = RUN["credentials_dir"]  # where the credentials are (generated if missing)
    zenoh_config: str | None = RUN["zenoh_config"]  # a full zenoh configuration file for the world's session
    tls_dir: Path | None = RUN["tls"]  # TLS on the bus (runtime/tls.py): the world's certificate, the robots' CA
    inproc_wire: bool = False  # inproc: pass messages as bytes (True) or as objects (False, same results)
    batched: bool = True  # inproc: every robot's step in one compiled loop where it can (agents/batched.py)
    progress: bool = RUN["progress"]
    run_id: str | None = RUN["run_id"]
    keep_trajectory: bool = True  # False: a sweep keeps only the summary of each run
    sweep_cell: dict[str, Any] | None = None  # the sweep's cell this run is, said in its summary
    preset_label: str | None = None  # how the summary names the preset (default: `preset` as given)
    robot_view: str = RUN["robot_view"]  # the robots' View in the recording: on, off, auto (up to ROBOT_VIEW_AUTO_MAX)
    dask: str | None = RUN["dask"]  # zenoh: the robot processes on this Dask cluster's workers (placement.py)
    group_radius_m: float | None = None  # the criterion's groups at this radius (default: the controller's R)
    # every robot's View, handed over after each tick (`swarmsplit explain`; inproc: the tick's own, over zenoh those
    # that have come in); the run is unchanged
    view_sink: Callable[[World, list[Any]], None] | None = None


@dataclass(slots=True)
class RunResult:
    summary: RunSummary
    exit_code: int
    message: str


class StopFlag:
    """Set by SIGINT/SIGTERM; the loop checks it between ticks."""

    def __init__(self) -> None:
        self.event = threading.Event()
        self.signal_name = ""

    def __call__(self) -> bool:
        return self.event.is_set()

    def handler(self, signum: int, _frame: Any) -> None:
        self.signal_name = signal.Signals(signum).name
        self.event.set()


def progress_bar(total: int, enabled: bool) -> Any:
    fmt = "{l_bar}{bar}| {n_fmt}/{total_fmt} ticks [{elapsed}<{remaining}, {rate_fmt}]{postfix}"
    return progress(total=total, unit="tick", desc="sim", enabled=enabled, bar_format=fmt)


def run(req: RunRequest) -> RunResult:
    """Stage a complete run; always leaves `summary.json` (and `run.rrd` unless disabled) in `req.out`."""
    make = controller_factory(req.controller, req.preset, req.controller_overrides)  # fail before anything starts
    output_dir(req.out)
    run_id = req.run_id or uuid.uuid4().hex[:12]
    info = RunInfo(
        run_id=run_id,
        preset=req.preset_label or req.preset,
        controller=req.controller,
        controller_config=to_dict(make.config),
        scenario_config=to_dict(req.scenario),
        provenance=provenance(),
        controller_overrides=req.controller_overrides,
        transport=req.transport,
        mode=req.mode,
        record=req.record,
        sweep_cell=req.sweep_cell,
    )
    radius = req.group_radius_m if req.group_radius_m is not None else neighbourhood_m(make.config)
    world = World(req.scenario, group_radius_m=radius)
    stop = StopFlag()
    # a run on a worker's thread (a Dask worker) leaves the signals to its process
    main = threading.current_thread() is threading.main_thread()
    old = {s: signal.signal(s, stop.handler) for s in (signal.SIGINT, signal.SIGTERM)} if main else {}
    robots: LocalRobots | DaskRobots = LocalRobots()
    recorder = None
    link: WorldLink | None = None
    outcome = Outcome(False, "not started", 0.0, 0)
    inproc_path: str | None = None
    events: list[dict[str, Any]] = []
    message = ""
    try:
        with ExitStack() as stack:
            if req.transport == "inproc":
                link, inproc_path = _inproc_robots(req, make, world)
            elif req.transport == "zenoh":
                link, robots = _zenoh_robots(req, run_id, world.n, stack, stop)
            else:
                raise WorldError(f"--transport: {req.transport!r} is not one of zenoh, inproc")
            view = _robot_view(req, world.n)
            if req.record:
                from swarmsplit.world.recording import Recorder

                recorder = Recorder(req.out / "run.rrd", run_id=run_id, world=world, robot_view=view)
            if view or req.view_sink is not None:
                world.view_robots = frozenset(range(world.n))
            bar = stack.enter_context(progress_bar(world.ticks, req.progress))
            clock = clock_for(req.mode, dt=world.dt, reply_timeout_s=req.scenario.lockstep.reply_timeout_s)
            observers = _observers(link, recorder, bar, view, req.view_sink)
            outcome = run_world(world, link, clock, observers=observers, should_stop=stop)
            events = list(link.events)  # before shutdown: agents leaving at the end are not losses
            if not outcome.completed:
                outcome.reason = f"interrupted by {stop.signal_name or 'signal'}"
    except WorldError as exc:
        message = str(exc)
        outcome = Outcome(False, message, outcome.wall_s, world.tick)
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        if recorder is not None:
            if link is not None and view:
                recorder.log_views(_take(link.views), world)
            recorder.close(world)
        stats = link.stats if link is not None else LinkStats()
        if isinstance(robots, DaskRobots):
            outcome.extra["placement_warnings"] = robots.warnings
        if inproc_path is not None:
            outcome.extra["inproc_path"] = inproc_path
        summary = build_summary(world, outcome, info, stats=stats, events=events, agents=robots.agents())
        if recorder is not None and (req.out / "run.rrd").exists():  # what the viewer checks the file against
            summary.outputs["recording_bytes"] = (req.out / "run.rrd").stat().st_size
        write_outputs(req.out, world, summary, trajectory=req.keep_trajectory)
    if outcome.completed:
        return RunResult(summary, Exit.OK, "completed")
    if stop():
        return RunResult(summary, Exit.INTERRUPTED, outcome.reason)
    return RunResult(summary, Exit.FAILED, message or outcome.reason)


def _robot_view(req: RunRequest, n: int) -> bool:
    """Whether the recording holds the robots' own view (docs/recording.md)."""
    from swarmsplit.world.recording import ROBOT_VIEW_AUTO_MAX

    return req.record and (req.robot_view == "on" or (req.robot_view == "auto" and n <= ROBOT_VIEW_AUTO_MAX))


def _inproc_robots(req: RunRequest, make: Any, world: World) -> tuple[WorldLink, str]:
    """Every controller in this process: all of them stepped together in one compiled loop where the run allows
    it (agents/batched.py, the same bits), else each robot's own controller; and which of the two, in words."""
    from swarmsplit.agents.interface import BUILTIN, controller_spec
    from swarmsplit.agents.process import Agent

    spec = controller_spec(req.controller)
    why = "messages passed as bytes" if req.inproc_wire else "the batched path turned off"
    if req.batched and not req.inproc_wire:
        from swarmsplit.agents.batched import BatchedControllers
        from swarmsplit.tools.experiment.batched import BatchedLink

        why = BatchedControllers.supports(spec, make.config, world.n) or ""
        if not why:
            return BatchedLink(world.n, make.config, pairing=spec == BUILTIN["pairing"]), "batched"
    link = InprocLink({i: Agent(i, make(i)) for i in range(world.n)}, wire=req.inproc_wire)
    return link, f"each robot's own controller: {why}"


def _zenoh_robots(
    req: RunRequest, run_id: str, n: int, stack: ExitStack, stop: StopFlag
) -> tuple[WorldLink, LocalRobots | DaskRobots]:
    """The world's bus, and the robot processes on it: spawned here, on a Dask cluster's workers, or started
    elsewhere by the user (`swarmsplit world`)."""
    robots: LocalRobots | DaskRobots = DaskRobots(req.dask) if req.dask else LocalRobots()
    wb = open_world_bus(
        Keys(run_id),
        n,
        listen=req.listen,
        connect=req.connect,
        secure=req.secure,
        credentials_dir=req.credentials_dir,
        zenoh_config=req.zenoh_config,
        tls_dir=req.tls_dir,
    )
    stack.callback(wb.close)
    log = stack.enter_context(open(req.out / "agents.log", "ab"))  # noqa: SIM115 (closed by the stack)
    # on the way out, last in first out: tell the robots the run is over, wait for them, then close the bus
    stack.callback(robots.stop)
    stack.callback(wb.link.announce_end, "world finished")
    if req.spawn_agents:
        robots.start(
            list(range(n)),
            log=log,
            credentials={i: wb.robot_credentials(i) for i in range(n)},
            run_id=run_id,
            endpoint=wb.endpoint,
            preset=req.preset,
            controller=req.controller,
            overrides=req.controller_overrides,
            extra=["--tls", str(req.tls_dir)] if req.tls_dir else None,
        )
    else:
        creds = f" --credentials-dir {wb.credentials_dir}" if wb.credentials_dir else ""
        creds += f" --tls DIR (with {req.tls_dir}/ca.pem)" if req.tls_dir else ""
        print(
            f"world: run {run_id} listening on {wb.endpoint}; start the robots with\n"
            f"  swarmsplit agent --ids 0-{n - 1} --run {run_id} --connect {wb.endpoint}{creds}",
            file=sys.stderr,
            flush=True,
        )
    log_path = req.out / "agents.log"
    wait_for_robots(
        wb.link,
        req.scenario.lockstep.join_timeout_s,
        should_stop=stop,
        why_missing=lambda missing: robots.why_missing(missing, log_path),
    )
    return wb.link, robots


def _take(queue: Any) -> list[Any]:
    """Everything in a deque that another thread appends to, taken without losing what comes meanwhile."""
    out = []
    while queue:
        out.append(queue.popleft())
    return out


def _observers(link: WorldLink, recorder: Any, bar: Any, view: bool, sink: Any) -> list[Any]:
    """The recording (with the robots' joining and leaving as events, and their Views if `view`), the Views to
    `sink` too, and the progress bar, after every tick."""
    seen_events = [0]

    def record(w: World) -> None:
        views = _take(link.views) if link.views else []
        if recorder is not None:
            recorder.log(w)
            if views and view:
                recorder.log_views(views, w)
            for e in link.events[seen_events[0] :]:
                recorder.log_event(w.t, f"robot {e['id']} {e['event']} at tick {e['tick']}")
            seen_events[0] = len(link.events)
        if sink is not None:
            sink(w, views)

    def show(w: World) -> None:
        bar.update(1)
        if w.tick % 16 == 0:
            bar.set_postfix_str(f"t={w.t:5.1f}s pol={w.polarization():.2f} groups={len(set(w.labels().tolist()))}")

    return ([record] if recorder is not None or sink is not None else []) + [show]
