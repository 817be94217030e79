"""`swarmsplit certs` and `netproxy`: TLS certificates for the bus, and a TCP proxy that makes a WAN of loopback."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from swarmsplit.runtime.processes import Exit
from swarmsplit.runtime.typed_toml import ConfigError
from swarmsplit.tools.cli.common import subcommand


def add(sub: Any) -> None:
    from swarmsplit.tools.netlab import netproxy

    p = subcommand(
        sub,
        "netproxy",
        help="a TCP proxy that adds delay, jitter and loss (a WAN on one machine)",
        description=netproxy.DESCRIPTION,
    )
    netproxy.add_args(p)
    p.set_defaults(func=netproxy.run)

    p = subcommand(
        sub,
        "certs",
        help="make a certificate authority and the world's certificate for --tls",
        description="Write DIR/ca.pem and DIR/ca-key.pem (a new authority) and DIR/world.pem and DIR/world-key.pem "
        "(the world's certificate for the given addresses) with openssl. The world's host needs all four (keep "
        "ca-key.pem private, or delete it); each robot's host needs ca.pem only.",
        epilog="example: swarmsplit certs tls --host 192.0.2.10 && swarmsplit world --listen tls/192.0.2.10:7447 "
        "--tls tls ...",
    )
    p.add_argument("dir", type=Path, metavar="DIR", help="where to write the four files")
    p.add_argument(
        "--host",
        action="append",
        default=[],
        metavar="ADDRESS",
        help="an IP address or host name the robots connect to (repeatable)",
    )
    p.add_argument("--days", type=int, default=365, help="validity (default: 365)")
    p.set_defaults(func=cmd_certs)


def cmd_certs(args: argparse.Namespace) -> int:
    from swarmsplit.runtime.tls import make_certificates

    if args.days < 1:
        raise ConfigError(f"--days: expected a positive number of days, got {args.days}")
    if args.check:
        import shutil

        if not args.host:
            raise ConfigError("--host: give at least one address or name the robots will connect to")
        if shutil.which("openssl") is None:
            raise ConfigError("swarmsplit certs needs the openssl command: apt-get install openssl")
        from swarmsplit.runtime.typed_toml import output_dir

        output_dir(args.dir, flag="DIR", create=False)
        print(f"swarmsplit certs: check passed: would write {args.dir}/ca.pem, world.pem and their keys")
        return Exit.OK
    files = make_certificates(args.dir, args.host, days=args.days)
    print(
        "wrote " + ", ".join(map(str, files)) + f"\nworld: --listen tls/{args.host[0]}:7447 --tls {args.dir}; "
        f"robots: --connect tls/{args.host[0]}:7447 --tls DIR holding a copy of {files[0]}"
    )
    return Exit.OK
