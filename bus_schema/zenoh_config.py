"""One helper that builds the zenoh configuration of every process (zenoh-python examples style).

Every process takes the same flags: `--mode`, `--connect`, `--listen`, `--zenoh-config`.
Multicast scouting stays off unless a configuration file turns it on: endpoints are explicit.
"""

from __future__ import annotations

import argparse
import json
import socket
from collections.abc import Sequence
from typing import Any


def make_config(
    *,
    mode: str = "peer",
    connect: Sequence[str] = (),
    listen: Sequence[str] = (),
    config_file: str | None = None,
) -> Any:
    """A zenoh.Config with explicit endpoints and multicast scouting off."""
    import zenoh  # imported here so that importing bus_schema never needs zenoh

    conf = zenoh.Config.from_file(config_file) if config_file else zenoh.Config()
    if mode not in ("peer", "client", "router"):
        raise ValueError(f"--mode: {mode!r} is not one of peer, client, router")
    conf.insert_json5("mode", json.dumps(mode))
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    if listen:
        conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    if not config_file:
        conf.insert_json5("scouting/multicast/enabled", "false")
    return conf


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


def config_from_args(args: argparse.Namespace) -> Any:
    return make_config(mode=args.mode, connect=args.connect, listen=args.listen, config_file=args.zenoh_config)


def free_tcp_port(host: str = "127.0.0.1") -> int:
    """A TCP port that is free now (the OS picks it, so parallel runs do not collide)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])
