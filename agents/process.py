"""One robot as an OS process: feeds its controller from the bus and publishes its replies.

It subscribes only to its own `rx` key (plus the run's control key and the world's liveliness) and
publishes only on its own `tx` key; it never sees a global position. It exits when the world ends
the run, when the world disappears, on SIGINT/SIGTERM, or when nothing arrives for too long.

    python -m swarmsplit.agents.process --id 3 --run RUN --connect tcp/127.0.0.1:7447 --preset calibrated
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

from swarmsplit.agents.config import DEFAULT_PRESET, PRESET_HELP, preset_sets
from swarmsplit.agents.interface import CONTROLLER_HELP, DEFAULT_CONTROLLER, SwarmController, controller_factory
from swarmsplit.bus_schema.keys import Keys
from swarmsplit.bus_schema.messages import (
    MAX_ROBOT_ID,
    Rx,
    SchemaError,
    Tx,
    View,
    decode_control,
    decode_rx,
    encode,
)
from swarmsplit.runtime.processes import Exit
from swarmsplit.runtime.security import authenticate, load_credentials
from swarmsplit.runtime.typed_toml import ConfigError, name_or_file, parse_sets
from swarmsplit.runtime.zenoh_session import BusError, add_zenoh_args, config_from_args, open_session


def spawn_agent(
    robot_id: int,
    *,
    run_id: str,
    endpoint: str | None,
    log: Any,
    preset: str = DEFAULT_PRESET,
    controller: str = DEFAULT_CONTROLLER,
    overrides: dict[str, Any] | None = None,
    credentials: Path | None = None,
    module: str = "swarmsplit.agents.process",
    extra: list[str] | None = None,
    own_session: bool = True,
) -> subprocess.Popen:
    """One robot process (`module`: the robot, or the bench's echo robot), connected to the world's endpoint,
    exiting with its parent. `own_session`: the leader of its own session and process group (a terminal's
    Ctrl-C reaches only the world, which stops it by its group); `swarmsplit agent --ids` keeps its robots in
    its own, so that Ctrl-C reaches them all."""
    cmd = [
        sys.executable,
        "-m",
        module,
        "--id",
        str(robot_id),
        "--run",
        run_id,
        "--mode",
        "client",
        *(["--connect", endpoint] if endpoint else []),
        "--exit-with-parent",
    ]
    if module == "swarmsplit.agents.process":
        cmd += ["--preset", preset, "--controller", controller]
        for key, value in (overrides or {}).items():
            cmd += ["--set", f"{key}={json.dumps(value)}"]
    if credentials is not None:
        cmd += ["--credentials", str(credentials)]  # a path: the password never appears on a command line
    cmd += extra or []
    return subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=log, stderr=log, start_new_session=own_session)


def agent_id(p: subprocess.Popen) -> int:
    return int(p.args[p.args.index("--id") + 1])


def add_controller_args(p: argparse.ArgumentParser) -> None:
    """Which controller a robot runs, and with which preset (shared with `swarmsplit agent`)."""
    p.add_argument(
        "--preset",
        default=DEFAULT_PRESET,
        type=name_or_file,
        metavar="NAME",
        help=f"{PRESET_HELP} (default: {DEFAULT_PRESET})",
    )
    p.add_argument("--controller", default=DEFAULT_CONTROLLER, metavar="MODULE:CLASS", help=CONTROLLER_HELP)
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a preset field, e.g. --set controller.pairing.c_star=2 as `swarmsplit run` takes it (the "
        "prefix may be left out here: every key is a preset field); repeatable",
    )


def robot_id(text: str) -> int:
    """A robot's id, as --id takes it: 0 to MAX_ROBOT_ID (bus_schema)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a robot id (an integer from 0), got {text!r}") from None
    if not 0 <= value <= MAX_ROBOT_ID:
        raise argparse.ArgumentTypeError(f"expected a robot id from 0 to {MAX_ROBOT_ID}, got {value}")
    return value


def add_robot_timeouts(p: Any) -> None:
    """When a robot gives up on its world (shared with `swarmsplit agent`)."""
    p.add_argument(
        "--idle-timeout-s",
        type=float,
        default=60.0,
        metavar="S",
        help="exit when no message has arrived for this long (default: 60)",
    )
    p.add_argument(
        "--world-timeout-s",
        type=float,
        default=2.5,
        metavar="S",
        help="once ticks have come, exit when none has come for this long: the world is gone (default: "
        "2.5; longer rides out a longer network partition)",
    )


def robot_parser(prog: str, description: str) -> argparse.ArgumentParser:
    """The flags of every process that plays a robot on the bus: who it is, which run, when to give up."""
    p = argparse.ArgumentParser(prog=prog, description=description)
    p.add_argument("--id", type=robot_id, required=True, help="robot id (0-based)")
    p.add_argument("--run", required=True, help="run id: the key-expression prefix shared with the world")
    add_robot_timeouts(p)
    p.add_argument(
        "--exit-with-parent",
        action="store_true",
        help="exit when the process that started this one is gone (used by `swarmsplit run`)",
    )
    p.add_argument(
        "--credentials",
        metavar="FILE",
        help="credentials file (JSON user/password, mode 0600) for a world that requires them",
    )
    add_zenoh_args(p, default_mode="client")
    return p


def build_parser() -> argparse.ArgumentParser:
    p = robot_parser("swarmsplit-agent", "Run one robot's controller on the zenoh bus.")
    add_controller_args(p)
    return p


class Agent:
    """The bus side of one robot: decode, step the controller, encode, count."""

    def __init__(self, robot_id: int, controller: SwarmController) -> None:
        self.robot_id = robot_id
        self.controller = controller
        self.received = 0
        self.rejected = 0
        self.last_tick = -1
        self.last_message = time.monotonic()
        self.work_cpu_s = 0.0  # thread CPU in handle(): decode, control step, encode
        self.publish_cpu_s = 0.0  # thread CPU in publishing the replies (counted by the caller)
        self._lock = threading.Lock()
        self._view_asked = False

    def handle(self, data: bytes) -> bytes | None:
        """Rx bytes -> Tx bytes, or None for a message to ignore (rejected, not mine, or old)."""
        self.last_message = time.monotonic()
        c0 = time.thread_time()
        try:
            rx = decode_rx(data)
        except SchemaError:
            self.rejected += 1
            return None
        tx = self.handle_rx(rx)
        out = None if tx is None else encode(tx)
        self.work_cpu_s += time.thread_time() - c0
        return out

    def handle_rx(self, rx: Rx) -> Tx | None:
        """A decoded Rx -> the controller's Tx, or None for a message that is not mine or is old."""
        with self._lock:
            if rx.robot_id != self.robot_id or rx.tick <= self.last_tick:
                self.rejected += 1
                return None
            self.received += 1
            self.last_tick = rx.tick
            self._view_asked = rx.view
            return self.controller.step(rx)

    def take_view(self) -> View | None:
        """The View the last Rx asked for (once), if the controller gives one: for after the Tx is out."""
        asked, self._view_asked = self._view_asked, False
        return self.controller.view(self.last_tick) if asked else None

    def cpu_report(self, process_cpu_s: float) -> str:
        """Where this process's CPU went, per tick answered (printed when the agent exits)."""
        per = 1e6 / max(1, self.received)
        rest = process_cpu_s - self.work_cpu_s - self.publish_cpu_s
        return (
            f"agent {self.robot_id}: CPU {1000 * process_cpu_s:.0f} ms over {self.received} ticks: "
            f"{per * self.work_cpu_s:.0f} us a tick decoding, stepping and encoding, "
            f"{per * self.publish_cpu_s:.0f} us publishing, {per * rest:.0f} us in zenoh's threads and the rest"
        )


class Stop:
    """Why the process ends: the first reason given wins."""

    def __init__(self) -> None:
        self.event = threading.Event()
        self.code, self.reason = Exit.OK, "stopped"

    def __call__(self, code: int, reason: str) -> None:
        if not self.event.is_set():
            self.code, self.reason = code, reason
            self.event.set()


def serve(agent: Any, bus: Any, keys: Keys, stop: Stop) -> None:
    """Declare this robot's keys on the bus: its Rx answered on zenoh's thread as it arrives."""
    import zenoh

    pub = bus.publisher(keys.tx(agent.robot_id))
    view_pub = bus.publisher(keys.view(agent.robot_id))

    def on_rx(sample: zenoh.Sample) -> None:
        out = agent.handle(sample.payload.to_bytes())
        if out is not None and not stop.event.is_set():
            c0 = time.thread_time()
            pub.put(out)
            agent.publish_cpu_s += time.thread_time() - c0
            view = agent.take_view() if hasattr(agent, "take_view") else None
            if view is not None:  # after the Tx: the world's tick never waits for it
                view_pub.put(encode(view))

    def on_control(sample: zenoh.Sample) -> None:
        try:
            ctl = decode_control(sample.payload.to_bytes())
        except SchemaError:
            agent.rejected += 1
            return
        if ctl.cmd == "end":
            stop(Exit.OK, f"run ended ({ctl.reason})" if ctl.reason else "run ended")

    def on_world(sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.DELETE:
            stop(Exit.WORLD_GONE, "world disappeared")
            return
        robots = keys.world_robots_of(str(sample.key_expr))
        if robots is not None and not 0 <= agent.robot_id < robots:  # it would wait, unanswered, to its timeout
            stop(
                Exit.USAGE,
                f"robot {agent.robot_id} is not in this run: its world runs {robots} robots (ids 0-{robots - 1})",
            )

    bus.subscriber(keys.rx(agent.robot_id), on_rx)
    bus.subscriber(keys.control, on_control)
    bus.watch_liveliness(keys.alive_world, on_world, history=True)  # history: a world already up says its N
    # declared last: when the world sees this token, the subscriber above is already routed
    bus.token(keys.alive_robot(agent.robot_id))


def watch(agent: Any, args: argparse.Namespace, stop: Stop) -> None:
    """The event loop of the main thread: wake every 0.1 s and end when the world is gone or silent."""
    parent = os.getppid()
    while not stop.event.wait(0.1):
        if getattr(args, "exit_with_parent", False) and os.getppid() != parent:
            stop(Exit.WORLD_GONE, "parent process gone")
        elif agent.received and time.monotonic() - agent.last_message > args.world_timeout_s:
            stop(Exit.WORLD_GONE, f"no tick for {args.world_timeout_s:g} s: the world is gone")
        elif time.monotonic() - agent.last_message > args.idle_timeout_s:
            stop(
                Exit.IDLE,
                f"nothing received for {args.idle_timeout_s:g} s: no world of run {args.run} has begun "
                f"with a robot {agent.robot_id} (--run and --id as the world printed them?)",
            )


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return start_robot(args.id, args)


def start_robot(robot_id: int, args: argparse.Namespace) -> int:
    """Robot `robot_id` from parsed flags (its controller, preset and --set; its run, bus flags, credentials and
    timeouts): its controller built, then run on the bus until the run ends (`run_robot`)."""
    if args.world_timeout_s <= 0 or args.idle_timeout_s <= 0:
        print(f"agent {robot_id}: --world-timeout-s and --idle-timeout-s take a time > 0", file=sys.stderr)
        return Exit.USAGE
    try:
        make = controller_factory(args.controller, args.preset, preset_sets(parse_sets(args.set)))
        agent = Agent(robot_id, make(robot_id))
    except (ConfigError, ValueError) as exc:
        print(f"agent {robot_id}: {exc}", file=sys.stderr)
        return Exit.USAGE
    return run_robot(agent, args)


def run_robot(agent: Any, args: argparse.Namespace) -> int:
    """A robot process's life on the bus: join, answer every Rx until the run ends, leave, report.

    `agent` is an `Agent` or anything with its `handle(bytes) -> bytes | None`, `received`, `rejected` and
    `last_message` (the bench's echo robot, tools/bench/echo_robot.py)."""
    try:
        keys = Keys(args.run)
        if not (args.connect or args.listen or args.zenoh_config):
            # multicast scouting is off (runtime/zenoh_session.py): with no endpoint a robot can find no world
            raise ConfigError("give --connect tcp/HOST:PORT, the endpoint the world listens on (its --listen)")
        conf = config_from_args(args)
        if args.credentials:
            authenticate(conf, load_credentials(args.credentials))
    except (ConfigError, ValueError) as exc:
        print(f"agent {agent.robot_id}: {exc}", file=sys.stderr)
        return Exit.USAGE
    stop = Stop()
    signal.signal(signal.SIGINT, lambda *_: stop(Exit.OK, "interrupted"))
    signal.signal(signal.SIGTERM, lambda *_: stop(Exit.OK, "terminated"))
    cpu0 = time.process_time()
    try:
        bus = open_session(conf)
    except BusError as exc:
        print(f"agent {agent.robot_id}: cannot join the world ({exc})", file=sys.stderr)
        return Exit.CONNECT
    with bus:
        serve(agent, bus, keys, stop)
        watch(agent, args, stop)
    # one write per line: agents share one log, and print() writes a line and its newline apart when unbuffered
    sys.stderr.write(f"agent {agent.robot_id}: {stop.reason}; {agent.received} ticks, {agent.rejected} rejected\n")
    if agent.received and hasattr(agent, "cpu_report"):
        sys.stderr.write(agent.cpu_report(time.process_time() - cpu0) + "\n")
    return stop.code


if __name__ == "__main__":
    sys.exit(main())
