"""Stage one run: the world in this process, one OS process per robot, recording and outputs.

The world opens the zenoh session the agents connect to (router mode, listening on loopback by
default: no separate router is needed). Agents are started with `subprocess` (fork + exec, never a
bare fork after `zenoh.open`), each in its own session so that a terminal's Ctrl-C reaches only
this process, which then ends every child it started, by pid.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from agents.config import load_preset
from bus_schema.keys import Keys
from bus_schema.security import credentials_path, robot_user, secure_world
from bus_schema.zenoh_config import free_tcp_port, make_config
from world.links import InprocLink, WorldLink, ZenohWorldLink
from world.lockstep import Outcome, build_summary, run_lockstep, run_realtime, write_outputs
from world.scenario import Scenario
from world.sim import World

AGENT_EXIT_GRACE_S = 3.0
EXIT_OK = 0
EXIT_FAILED = 1
EXIT_INTERRUPTED = 130


class RunError(RuntimeError):
    """A run that could not start or complete; the message says why."""


@dataclass(slots=True)
class RunRequest:
    scenario: Scenario
    preset: str
    out: Path
    record: bool = True
    transport: str = "zenoh"  # or "inproc"
    listen: str | None = None  # zenoh endpoint of the world; default: a free loopback port
    connect: str | None = None  # an existing zenoh router (zenohd) to join instead of being the router
    progress: bool = True
    run_id: str | None = None
    controller_overrides: dict[str, Any] = field(default_factory=dict)  # dotted keys of the preset
    inproc_wire: bool = False  # inproc: pass messages as bytes (True) or as objects (False, same results)
    spawn_agents: bool = True  # False: `swarmsplit world`, the robots come from elsewhere
    mode: str = "lockstep"  # or "realtime": tick on the wall clock
    secure: bool = True  # zenoh: per-robot credentials and access control (bus_schema.security)
    credentials_dir: Path | None = None  # where the credentials are (generated if missing); default: a temp dir
    zenoh_config: str | None = None  # a full zenoh configuration file for the world's session


@dataclass(slots=True)
class RunResult:
    summary: dict[str, Any]
    exit_code: int
    message: str


class _StopFlag:
    """Set by SIGINT/SIGTERM; the loop checks it between ticks."""

    def __init__(self) -> None:
        self.event = threading.Event()
        self.signal_name = ""

    def __call__(self) -> bool:
        return self.event.is_set()

    def handler(self, signum: int, _frame: Any) -> None:
        self.signal_name = signal.Signals(signum).name
        self.event.set()


def spawn_agent(
    robot_id: int,
    *,
    run_id: str,
    preset: str,
    endpoint: str,
    log: Any,
    overrides: dict[str, Any] | None = None,
    credentials: Path | None = None,
    echo_bytes: int = 0,
) -> subprocess.Popen:
    """One robot process, connected to the world's endpoint."""
    cmd = [
        sys.executable,
        "-m",
        "agents.process",
        "--id",
        str(robot_id),
        "--run",
        run_id,
        "--preset",
        preset,
        "--mode",
        "client",
        "--connect",
        endpoint,
        "--exit-with-parent",
    ]
    for key, value in (overrides or {}).items():
        cmd += ["--set", f"{key}={json.dumps(value)}"]
    if credentials is not None:
        cmd += ["--credentials", str(credentials)]  # a path: the password never appears on a command line
    if echo_bytes:
        cmd += ["--echo-bytes", str(echo_bytes)]  # the bare-bus floor of `swarmsplit bench`
    return subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=log, stderr=log, start_new_session=True)


def _agent_id(p: subprocess.Popen) -> int:
    return int(p.args[p.args.index("--id") + 1])


def stop_processes(procs: list[subprocess.Popen], grace_s: float = AGENT_EXIT_GRACE_S) -> None:
    """Wait for children to exit; SIGTERM then SIGKILL the ones that do not, by pid."""
    deadline = time.monotonic() + grace_s
    for p in procs:
        left = deadline - time.monotonic()
        try:
            p.wait(timeout=max(left, 0.01))
        except subprocess.TimeoutExpired:
            pass
    for sig, wait_s in ((signal.SIGTERM, 2.0), (signal.SIGKILL, 2.0)):
        alive = [p for p in procs if p.poll() is None]
        if not alive:
            return
        for p in alive:
            try:
                os.kill(p.pid, sig)
            except ProcessLookupError:
                pass
        for p in alive:
            try:
                p.wait(timeout=wait_s)
            except subprocess.TimeoutExpired:
                pass


def _progress(total: int, enabled: bool) -> Any:
    from tqdm import tqdm

    return tqdm(
        total=total,
        unit="tick",
        desc="sim",
        disable=not enabled,
        file=sys.stderr,
        dynamic_ncols=True,
        mininterval=0.5,
        bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} ticks [{elapsed}<{remaining}, {rate_fmt}]{postfix}",
    )


def run(req: RunRequest) -> RunResult:
    """Stage a complete run; always leaves `summary.json` (and `run.rrd` unless disabled) in `req.out`."""
    preset = load_preset(req.preset, req.controller_overrides)  # fail before anything starts
    req.out.mkdir(parents=True, exist_ok=True)
    run_id = req.run_id or uuid.uuid4().hex[:12]
    world = World(req.scenario)
    stop = _StopFlag()
    old = {s: signal.signal(s, stop.handler) for s in (signal.SIGINT, signal.SIGTERM)}
    procs: list[subprocess.Popen] = []
    recorder = None
    link: WorldLink | None = None
    outcome = Outcome(False, "not started", 0.0, 0)
    events: list[dict[str, Any]] | None = None
    message = ""
    try:
        with ExitStack() as stack:
            if req.transport == "inproc":
                from agents.controller import Controller
                from agents.process import Agent

                handlers = {i: Agent(i, Controller(i, preset)) for i in range(world.n)}
                link = InprocLink(handlers, wire=req.inproc_wire)
            elif req.transport == "zenoh":
                import zenoh

                if req.connect:
                    # an existing router carries the bus; its own configuration does authentication and
                    # access control (bus_schema.security.acl gives the list to put there)
                    endpoint = req.connect
                    conf = make_config(mode="client", connect=[endpoint], config_file=req.zenoh_config)
                else:
                    endpoint = req.listen or f"tcp/127.0.0.1:{free_tcp_port()}"
                    conf = make_config(mode="router", listen=[endpoint], config_file=req.zenoh_config)
                cred_dir = None
                if req.secure and not req.connect:
                    cred_dir = req.credentials_dir
                    if cred_dir is None:
                        cred_dir = Path(tempfile.mkdtemp(prefix="swarmsplit-credentials-"))
                        stack.callback(shutil.rmtree, cred_dir, True)
                    secure_world(conf, keys=Keys(run_id), robots=world.n, directory=cred_dir)
                try:
                    session = zenoh.open(conf)
                except Exception as exc:  # zenoh.ZError: endpoint in use, unreachable router, bad config
                    raise RunError(f"cannot open the world's zenoh session on {endpoint}: {exc}") from None
                stack.callback(session.close)
                link = ZenohWorldLink(session, Keys(run_id), world.n)
                stack.callback(link.close)
                log = stack.enter_context(open(req.out / "agents.log", "ab"))
                if req.spawn_agents:
                    procs = [
                        spawn_agent(i, run_id=run_id, preset=req.preset, endpoint=endpoint, log=log,
                                    overrides=req.controller_overrides,
                                    credentials=credentials_path(cred_dir, robot_user(i)) if cred_dir else None)
                        for i in range(world.n)
                    ]  # fmt: skip
                else:
                    creds = f" --credentials-dir {cred_dir}" if cred_dir else ""
                    print(
                        f"world: run {run_id} listening on {endpoint}; start the robots with\n"
                        f"  swarmsplit agent --ids 0-{world.n - 1} --run {run_id} --connect {endpoint}{creds}",
                        file=sys.stderr,
                        flush=True,
                    )
                stack.callback(stop_processes, procs)
                stack.callback(link.announce_end, "world finished")
                missing = link.wait_for_robots(req.scenario.lockstep.join_timeout_s, should_stop=stop)
                if missing and not stop():
                    dead = {_agent_id(p): p.returncode for p in procs if p.poll() is not None}
                    detail = f"; exited early (id: code): {dead}" if dead else ""
                    raise RunError(
                        f"robots {missing} did not join within {req.scenario.lockstep.join_timeout_s:g} s"
                        f"{detail}; see {req.out / 'agents.log'}"
                    )
            else:
                raise RunError(f"--transport: {req.transport!r} is not one of zenoh, inproc")

            if req.record:
                from world.recording import Recorder

                recorder = Recorder(req.out / "run.rrd", run_id=run_id, world=world)
            bar = stack.enter_context(_progress(world.ticks, req.progress))

            seen_events = [0]

            def on_tick(w: World) -> None:
                if recorder is not None:
                    recorder.log(w)
                    for e in link.events[seen_events[0] :]:
                        recorder.log_event(w.t, f"robot {e['id']} {e['event']} at tick {e['tick']}")
                    seen_events[0] = len(link.events)
                bar.update(1)
                if w.tick % 16 == 0:
                    bar.set_postfix_str(
                        f"t={w.t:5.1f}s pol={w.polarization():.2f} groups={len(set(w.labels().tolist()))}"
                    )

            loop = run_realtime if req.mode == "realtime" else run_lockstep
            outcome = loop(world, link, on_tick=on_tick, should_stop=stop)
            events = list(link.events)  # before shutdown: agents leaving at the end are not losses
            if not outcome.completed:
                outcome.reason = f"interrupted by {stop.signal_name or 'signal'}"
    except RunError as exc:
        message = str(exc)
        outcome = Outcome(False, message, outcome.wall_s, world.tick)
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        if recorder is not None:
            recorder.close()
        agents = [{"id": _agent_id(p), "pid": p.pid, "exit_code": p.returncode} for p in procs]
        summary = build_summary(
            world,
            outcome,
            preset=req.preset,
            link=link or InprocLink({}),
            agents=agents,
            transport=req.transport,
            events=events,
            mode=req.mode,
        )
        summary["run_id"] = run_id
        summary["controller"] = preset.to_dict()
        summary["controller_overrides"] = req.controller_overrides
        summary["outputs"] = {
            "summary": "summary.json",
            "trajectory": "trajectory.npz",
            "recording": "run.rrd" if req.record else None,
        }
        write_outputs(req.out, world, summary)
    if outcome.completed:
        return RunResult(summary, EXIT_OK, "completed")
    if stop():
        return RunResult(summary, EXIT_INTERRUPTED, outcome.reason)
    return RunResult(summary, EXIT_FAILED, message or outcome.reason)
