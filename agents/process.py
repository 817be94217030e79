"""One robot as an OS process: feeds its controller from the bus and publishes its replies.

It subscribes only to its own `rx` key (plus the run's control key and the world's liveliness) and
publishes only on its own `tx` key; it never sees a global position. It exits when the world ends
the run, when the world disappears, on SIGINT/SIGTERM, or when nothing arrives for too long.

    python -m agents.process --id 3 --run RUN --connect tcp/127.0.0.1:7447 --preset calibrated
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
import time
from typing import Any

from agents.interface import DEFAULT_CONTROLLER, SwarmController, controller_factory
from bus_schema.keys import Keys
from bus_schema.messages import Rx, SchemaError, Tx, View, decode_control, decode_rx, encode
from support.security import authenticate, load_credentials
from support.typed_toml import ConfigError, parse_sets
from support.zenoh_session import BusError, add_zenoh_args, config_from_args, open_session

EXIT_OK = 0
EXIT_USAGE = 2
EXIT_WORLD_GONE = 3
EXIT_IDLE = 4
EXIT_CONNECT = 5


def add_controller_arg(p: argparse.ArgumentParser) -> None:
    """`--controller`, as every command that starts robots takes it."""
    p.add_argument(
        "--controller",
        default=DEFAULT_CONTROLLER,
        metavar="MODULE:CLASS",
        help="the robots' controller: pairing (the paper's, default), flocking (the same without pairing: a "
        "baseline), or any module:Class that meets agents/interface.py",
    )


def add_controller_args(p: argparse.ArgumentParser) -> None:
    """Which controller a robot runs, and with which preset (shared with `swarmsplit agent`)."""
    p.add_argument("--preset", default="calibrated", help="controller preset name or TOML file (default: calibrated)")
    add_controller_arg(p)
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a preset field, e.g. --set pairing.c_star=2 (repeatable)",
    )


def robot_parser(prog: str, description: str) -> argparse.ArgumentParser:
    """The flags of every process that plays a robot on the bus: who it is, which run, when to give up."""
    p = argparse.ArgumentParser(prog=prog, description=description)
    p.add_argument("--id", type=int, required=True, help="robot id (0-based)")
    p.add_argument("--run", required=True, help="run id: the key-expression prefix shared with the world")
    p.add_argument(
        "--idle-timeout-s",
        type=float,
        default=60.0,
        help="exit when no message has arrived for this long (default: 60)",
    )
    p.add_argument(
        "--world-timeout-s",
        type=float,
        default=2.5,
        help="once ticks have come, exit when none has come for this long: the world is gone (default: 2.5)",
    )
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
        view = getattr(self.controller, "view", None)
        return view(self.last_tick) if asked and view is not None else None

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
        self.code, self.reason = EXIT_OK, "stopped"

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
            stop(EXIT_OK, f"run ended ({ctl.reason})" if ctl.reason else "run ended")

    def on_world(sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.DELETE:
            stop(EXIT_WORLD_GONE, "world disappeared")

    bus.subscriber(keys.rx(agent.robot_id), on_rx)
    bus.subscriber(keys.control, on_control)
    bus.watch_liveliness(keys.alive_world, on_world)
    # declared last: when the world sees this token, the subscriber above is already routed
    bus.token(keys.alive_robot(agent.robot_id))


def watch(agent: Any, args: argparse.Namespace, stop: Stop) -> None:
    """The event loop of the main thread: wake every 0.1 s and end when the world is gone or silent."""
    parent = os.getppid()
    while not stop.event.wait(0.1):
        if args.exit_with_parent and os.getppid() != parent:
            stop(EXIT_WORLD_GONE, "parent process gone")
        elif agent.received and time.monotonic() - agent.last_message > args.world_timeout_s:
            stop(EXIT_WORLD_GONE, f"no tick for {args.world_timeout_s:g} s: the world is gone")
        elif time.monotonic() - agent.last_message > args.idle_timeout_s:
            stop(EXIT_IDLE, f"nothing received for {args.idle_timeout_s:g} s")


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        agent = Agent(args.id, controller_factory(args.controller, args.preset, parse_sets(args.set))(args.id))
    except (ConfigError, ValueError) as exc:
        print(f"agent {args.id}: {exc}", file=sys.stderr)
        return EXIT_USAGE
    return run_robot(agent, args)


def run_robot(agent: Any, args: argparse.Namespace) -> int:
    """A robot process's life on the bus: join, answer every Rx until the run ends, leave, report.

    `agent` is an `Agent` or anything with its `handle(bytes) -> bytes | None`, `received`, `rejected` and
    `last_message` (the bench's echo robot, tools/echo_robot.py)."""
    try:
        keys = Keys(args.run)
        conf = config_from_args(args)
        if args.credentials:
            authenticate(conf, load_credentials(args.credentials))
    except (ConfigError, ValueError) as exc:
        print(f"agent {agent.robot_id}: {exc}", file=sys.stderr)
        return EXIT_USAGE
    stop = Stop()
    signal.signal(signal.SIGINT, lambda *_: stop(EXIT_OK, "interrupted"))
    signal.signal(signal.SIGTERM, lambda *_: stop(EXIT_OK, "terminated"))
    cpu0 = time.process_time()
    try:
        bus = open_session(conf)
    except BusError as exc:
        print(f"agent {agent.robot_id}: cannot join the world ({exc})", file=sys.stderr)
        return EXIT_CONNECT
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
