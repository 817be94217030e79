"""Joining the zenoh bus: one helper builds every process's configuration (zenoh-python examples style), one
opens the session and undoes everything declared on it.

Every process takes the same flags: `--mode`, `--connect`, `--listen`, `--zenoh-config`.
Multicast scouting stays off unless a configuration file turns it on: endpoints are explicit.
"""

from __future__ import annotations

import argparse
import json
import re
import socket
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from swarmsplit.runtime.typed_toml import ConfigError


def make_config(
    *,
    mode: str = "peer",
    connect: Sequence[str] = (),
    listen: Sequence[str] = (),
    config_file: str | None = None,
    tls_dir: str | Path | None = None,
) -> Any:
    """A zenoh.Config with explicit endpoints and multicast scouting off; with `tls_dir`, TLS on every link
    (runtime/tls.py: every endpoint must then be tls/HOST:PORT)."""
    import zenoh  # imported here: the controller's modules never need zenoh

    from swarmsplit.runtime.tls import apply_tls, check_endpoints

    if mode not in ("peer", "client", "router"):
        raise ConfigError(f"--mode: {mode!r} is not one of peer, client, router")
    check_endpoints([*connect, *listen], tls=tls_dir is not None)
    if config_file and not Path(config_file).is_file():
        raise ConfigError(f"--zenoh-config {config_file}: no such file")
    try:
        conf = zenoh.Config.from_file(config_file) if config_file else zenoh.Config()
    except Exception as exc:  # zenoh.ZError: not JSON5, or not a zenoh configuration
        raise ConfigError(f"--zenoh-config {config_file}: not a zenoh configuration ({exc})") from None
    conf.insert_json5("mode", json.dumps(mode))
    for flag, key, endpoints in (("--connect", "connect/endpoints", connect), ("--listen", "listen/endpoints", listen)):
        for e in endpoints:
            check_port(flag, e)
            try:
                conf.insert_json5(key, json.dumps([e]))  # one at a time: the error names the bad one
            except Exception:  # zenoh.ZError
                raise ConfigError(f"{flag} {e!r}: not a zenoh endpoint (e.g. tcp/127.0.0.1:7447)") from None
        if endpoints:
            conf.insert_json5(key, json.dumps(list(endpoints)))
    if not config_file:
        conf.insert_json5("scouting/multicast/enabled", "false")
    if tls_dir is not None:
        apply_tls(conf, tls_dir, listening=bool(listen))
    return conf


def check_port(flag: str, endpoint: str) -> None:
    """A tcp/, udp/, tls/ or quic/ endpoint's port is 0-65535 (0 lets the system choose, for --listen); zenoh
    would accept 99999 here and refuse it only when the session opens."""
    proto, _, rest = endpoint.partition("/")
    if proto not in ("tcp", "udp", "tls", "quic") or ":" not in rest:
        return
    port = rest.rsplit(":", 1)[1].split("#", 1)[0]
    if not port.isdigit() or int(port) > 65535:
        raise ConfigError(f"{flag} {endpoint!r}: the port {port!r} is not 0-65535 (e.g. tcp/127.0.0.1:7447)")


def add_zenoh_args(parser: argparse.ArgumentParser, *, default_mode: str) -> None:
    g = parser.add_argument_group("zenoh")
    g.add_argument(
        "--mode",
        default=default_mode,
        choices=("peer", "client", "router"),
        help=f"zenoh session mode (default: {default_mode})",
    )
    g.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="endpoint to connect to, e.g. tcp/127.0.0.1:7447 (repeatable)",
    )
    g.add_argument(
        "--listen",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="endpoint to listen on, e.g. tcp/127.0.0.1:7447 (repeatable)",
    )
    g.add_argument(
        "--zenoh-config",
        default=None,
        metavar="FILE.json5",
        help="a full zenoh configuration file; flags above override its endpoints and mode",
    )
    add_tls_arg(g)


def add_tls_arg(parser: Any) -> None:
    """`--tls DIR`, as every process on the bus takes it (runtime/tls.py)."""
    parser.add_argument(
        "--tls",
        metavar="DIR",
        help="encrypt the bus with TLS: DIR/ca.pem checks the world's certificate (the world also needs DIR/world.pem "
        "and DIR/world-key.pem; `swarmsplit certs DIR --host ADDRESS` makes them); endpoints are tls/HOST:PORT",
    )


def config_from_args(args: argparse.Namespace) -> Any:
    return make_config(
        mode=args.mode,
        connect=args.connect,
        listen=args.listen,
        config_file=args.zenoh_config,
        tls_dir=getattr(args, "tls", None),
    )


def free_tcp_port(host: str = "127.0.0.1") -> int:
    """A TCP port that is free now (the OS picks it, so parallel runs do not collide)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


CLOSE_TIMEOUT_S = 3.0  # how long a process waits for zenoh's close before it exits without it


class Declared:
    """A zenoh session and everything declared on it, undeclared in reverse order and the session closed on exit.

    A Python process with an open session can hang at exit: every process entry opens its session with
    `open_session` and lets this undo it explicitly, never from an atexit handler.
    """

    def __init__(self, session: Any) -> None:
        self.session = session
        self._declared: list[Any] = []

    def keep(self, entity: Any) -> Any:
        self._declared.append(entity)
        return entity

    def publisher(self, key: str, **kw: Any) -> Any:
        return self.keep(self.session.declare_publisher(key, **kw))

    def subscriber(self, key: str, callback: Any) -> Any:
        return self.keep(self.session.declare_subscriber(key, callback))

    def watch_liveliness(self, key: str, callback: Any, *, history: bool = False) -> Any:
        return self.keep(self.session.liveliness().declare_subscriber(key, callback, history=history))

    def token(self, key: str) -> Any:
        return self.keep(self.session.liveliness().declare_token(key))

    def undeclare(self) -> None:
        """Undeclare everything declared here (the session stays open)."""
        for d in reversed(self._declared):
            try:
                d.undeclare()
            except Exception:  # the other end may be gone already
                pass
        self._declared = []

    def close(self, timeout_s: float = CLOSE_TIMEOUT_S) -> bool:
        """Undeclare everything and close the session; False when the close did not end within `timeout_s`.

        zenoh's close waits on peers that a partition took away (tens of seconds, its lease and link timeouts):
        the close goes on in a daemon thread while this process carries on to its exit, so that a world whose
        robot host vanished still exits when its run is done (docs/operations.md, "When the network misbehaves")."""
        self.undeclare()

        def close() -> None:
            try:
                self.session.close()
            except Exception:
                pass

        closer = threading.Thread(target=close, name="zenoh-close", daemon=True)
        closer.start()
        closer.join(timeout_s)
        return not closer.is_alive()

    def __enter__(self) -> Declared:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class BusError(RuntimeError):
    """A zenoh session that could not be opened: endpoint in use, unreachable, refused, bad configuration."""


def open_session(conf: Any) -> Declared:
    """Open a zenoh session; `BusError` with zenoh's reason when it cannot be opened."""
    import zenoh

    try:
        return Declared(zenoh.open(conf))
    except Exception as exc:  # zenoh.ZError, for every way a session can fail to open
        raise BusError(zenoh_reason(exc)) from None


def zenoh_reason(exc: BaseException) -> str:
    """zenoh's error as a user reads it: its reason, without the Rust source file it was raised in."""
    text = re.sub(r"\s+at /\S+\.rs:\d+\.?", "", str(exc)).strip().rstrip("!").strip()
    endpoints = re.findall(r"(?:Single\()?([a-z]+/[^\s,\])]+)\)?", text) if "any of [" in text else []
    if text.startswith("Unable to connect to any of") and endpoints:
        return f"nothing answers at {', '.join(endpoints)}"
    return text
