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

from agents.config import load_preset
from agents.controller import Controller
from bus_schema.keys import Keys
from bus_schema.messages import Rx, SchemaError, Tx, decode_control, decode_rx, encode
from bus_schema.security import authenticate, load_credentials
from bus_schema.toml_schema import ConfigError, parse_sets
from bus_schema.zenoh_config import add_zenoh_args, config_from_args

EXIT_OK = 0
EXIT_USAGE = 2
EXIT_WORLD_GONE = 3
EXIT_IDLE = 4
EXIT_CONNECT = 5


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="swarmsplit-agent", description="Run one robot's controller on the zenoh bus.")
    p.add_argument("--id", type=int, required=True, help="robot id (0-based)")
    p.add_argument("--run", required=True, help="run id: the key-expression prefix shared with the world")
    p.add_argument("--preset", default="calibrated", help="controller preset name or TOML file (default: calibrated)")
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
    p.add_argument("--echo-bytes", type=int, default=0, metavar="N", help=argparse.SUPPRESS)  # bench floor only
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a preset field, e.g. --set pairing.c_star=2 (repeatable)",
    )
    add_zenoh_args(p, default_mode="client")
    return p


class Agent:
    """The bus side of one robot: decode, step the controller, encode, count."""

    def __init__(self, robot_id: int, controller: Controller) -> None:
        self.robot_id = robot_id
        self.controller = controller
        self.received = 0
        self.rejected = 0
        self.last_tick = -1
        self.last_message = time.monotonic()
        self.work_cpu_s = 0.0  # thread CPU in handle(): decode, control step, encode
        self.publish_cpu_s = 0.0  # thread CPU in publishing the replies (counted by the caller)
        self._lock = threading.Lock()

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

    def cpu_report(self, process_cpu_s: float) -> str:
        """Where this process's CPU went, per tick answered (printed when the agent exits)."""
        per = 1e6 / max(1, self.received)
        rest = process_cpu_s - self.work_cpu_s - self.publish_cpu_s
        return (
            f"agent {self.robot_id}: CPU {1000 * process_cpu_s:.0f} ms over {self.received} ticks: "
            f"{per * self.work_cpu_s:.0f} us a tick decoding, stepping and encoding, "
            f"{per * self.publish_cpu_s:.0f} us publishing, {per * rest:.0f} us in zenoh's threads and the rest"
        )

    def handle_rx(self, rx: Rx) -> Tx | None:
        """A decoded Rx -> the controller's Tx, or None for a message that is not mine or is old."""
        with self._lock:
            if rx.robot_id != self.robot_id or rx.tick <= self.last_tick:
                self.rejected += 1
                return None
            self.received += 1
            self.last_tick = rx.tick
            return self.controller.step(rx)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        keys = Keys(args.run)
        controller = Controller(args.id, load_preset(args.preset, parse_sets(args.set)))
    except (ConfigError, ValueError) as exc:
        print(f"agent {args.id}: {exc}", file=sys.stderr)
        return EXIT_USAGE

    import zenoh  # the controller above never needs it

    stop = threading.Event()
    why = {"code": EXIT_OK, "reason": "stopped"}

    def finish(code: int, reason: str) -> None:
        if not stop.is_set():
            why.update(code=code, reason=reason)
            stop.set()

    signal.signal(signal.SIGINT, lambda *_: finish(EXIT_OK, "interrupted"))
    signal.signal(signal.SIGTERM, lambda *_: finish(EXIT_OK, "terminated"))

    agent = Agent(args.id, controller)
    cpu0 = time.process_time()
    parent = os.getppid()
    conf = config_from_args(args)
    if args.credentials:
        try:
            authenticate(conf, load_credentials(args.credentials))
        except ValueError as exc:
            print(f"agent {args.id}: {exc}", file=sys.stderr)
            return EXIT_USAGE
    try:
        session = zenoh.open(conf)
    except Exception as exc:  # zenoh raises ZError for refused or unauthenticated connections
        print(f"agent {args.id}: cannot join the world ({type(exc).__name__}: {exc})", file=sys.stderr)
        return EXIT_CONNECT
    declared = []
    try:
        pub = session.declare_publisher(keys.tx(args.id))
        declared.append(pub)

        pad = bytes(max(0, args.echo_bytes - 8))

        def on_rx(sample: zenoh.Sample) -> None:
            if args.echo_bytes > 0:  # the bare-bus floor of `swarmsplit bench`: no decoding, no controller
                agent.last_message = time.monotonic()
                agent.received += 1
                pub.put(sample.payload.to_bytes()[:8] + pad)
                return
            out = agent.handle(sample.payload.to_bytes())
            if out is not None and not stop.is_set():
                c0 = time.thread_time()
                pub.put(out)
                agent.publish_cpu_s += time.thread_time() - c0

        def on_control(sample: zenoh.Sample) -> None:
            try:
                ctl = decode_control(sample.payload.to_bytes())
            except SchemaError:
                agent.rejected += 1
                return
            if ctl.cmd == "end":
                finish(EXIT_OK, f"run ended ({ctl.reason})" if ctl.reason else "run ended")

        def on_world(sample: zenoh.Sample) -> None:
            if sample.kind == zenoh.SampleKind.DELETE:
                finish(EXIT_WORLD_GONE, "world disappeared")

        declared.append(session.declare_subscriber(keys.rx(args.id), on_rx))
        declared.append(session.declare_subscriber(keys.control, on_control))
        declared.append(session.liveliness().declare_subscriber(keys.alive_world, on_world))
        # declared last: when the world sees this token, the subscriber above is already routed
        declared.append(session.liveliness().declare_token(keys.alive_robot(args.id)))

        while not stop.wait(0.1):
            if args.exit_with_parent and os.getppid() != parent:
                finish(EXIT_WORLD_GONE, "parent process gone")
            elif agent.received and time.monotonic() - agent.last_message > args.world_timeout_s:
                finish(EXIT_WORLD_GONE, f"no tick for {args.world_timeout_s:g} s: the world is gone")
            elif time.monotonic() - agent.last_message > args.idle_timeout_s:
                finish(EXIT_IDLE, f"nothing received for {args.idle_timeout_s:g} s")
    finally:
        for d in reversed(declared):
            try:
                d.undeclare()
            except Exception:  # the session may already be gone with the world
                pass
        session.close()
    # one write per line: agents share one log, and print() writes a line and its newline apart when unbuffered
    sys.stderr.write(f"agent {args.id}: {why['reason']}; {agent.received} ticks, {agent.rejected} rejected\n")
    if agent.received and args.echo_bytes == 0:
        sys.stderr.write(agent.cpu_report(time.process_time() - cpu0) + "\n")
    return int(why["code"])


if __name__ == "__main__":
    sys.exit(main())
