"""The `swarmsplit` command line: a thin layer over the Python API (tools/api.py), one module per command.

    swarmsplit run | world | reproduce     tools/cli/run.py       one run, the world alone, the paper reproduced
    swarmsplit explain                     tools/cli/explain.py   why a run split or did not, as its robots saw it
    swarmsplit sweep | ablate | optimize   tools/cli/studies.py   many runs, and their tables
    swarmsplit table                       tools/cli/studies.py
    swarmsplit bench                       tools/cli/bench.py     speed, scaling, memory, the recording's cost
    swarmsplit view                        tools/cli/view.py      the rerun viewer
    swarmsplit agent                       tools/cli/robots.py    robot processes that join a world
    swarmsplit certs | netproxy            tools/cli/network.py      TLS for the bus, a WAN on loopback

Each command module adds its parsers (`add(sub)`) and their functions; `main` parses, calls, and turns a
ConfigError into one line and exit status 2, Ctrl-C into one line and 130.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys

from swarmsplit.runtime.processes import Exit
from swarmsplit.runtime.typed_toml import ConfigError
from swarmsplit.tools.cli.common import Parser, one_line

# command modules, in the order `swarmsplit --help` lists their commands
COMMANDS = ("run", "explain", "studies", "bench", "view", "robots", "network")


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="swarmsplit",
        description="Flock splitting of E-puck robots by self-organized pairing: every robot its own process "
        "on a zenoh bus, one world process, every run recorded with rerun.",
    )
    parser.add_argument(
        "--check", action="store_true", help="check every option and file of the command; start nothing"
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"swarmsplit.tools.cli.{name}").add(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    # Ctrl-C (SIGINT) stops a command and keeps what it made, exit 130, whatever this process inherited: a shell
    # without job control starts a background `&` command with SIGINT ignored, and Python then raises nothing
    signal.signal(signal.SIGINT, signal.default_int_handler)
    parser = build_parser()
    args = parser.parse_args(argv)
    args.check = args.check or getattr(args, "check_here", False)  # `swarmsplit --check run` or `run --check`
    try:
        return int(args.func(args))
    except ConfigError as exc:
        print(f"swarmsplit {args.command}: error: {one_line(str(exc))}", file=sys.stderr)
        return Exit.USAGE
    except KeyboardInterrupt:  # Ctrl-C in a command that has nothing of its own to save (run and sweep do)
        print(f"swarmsplit {args.command}: interrupted", file=sys.stderr)
        return Exit.INTERRUPTED
    except BrokenPipeError:  # `swarmsplit results | head`: the reader left; what was to be written is not needed
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second error as Python flushes at exit
        return Exit.OK


__all__ = ["build_parser", "main"]
