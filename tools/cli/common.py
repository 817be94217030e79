"""What every `swarmsplit` command shares: the parser that says an error in one line, the flags of a run, and
the small parsers of lists. Each flag is declared here once; the commands (tools/cli/*.py) take them."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any, NoReturn

from swarmsplit.agents.config import DEFAULT_PRESET
from swarmsplit.agents.process import add_controller_arg
from swarmsplit.runtime.processes import default_jobs
from swarmsplit.runtime.typed_toml import ConfigError, name_or_file, parse_sets

MAX_SEEDS = 100_000  # seeds (or trials) of one sweep or study: its cells are listed up front


def one_line(text: str) -> str:
    """An error as one printable line: a user's bytes (a newline, a control character) escaped, not printed."""
    return "".join(ch if ch.isprintable() else repr(ch)[1:-1] for ch in " ".join(text.split("\n")))


class Parser(argparse.ArgumentParser):
    """argparse with a one-line error (the option and what is wrong with it; --help has the usage)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {one_line(message)} (see {self.prog} --help)\n")


def positive_ints(text: str, flag: str) -> list[int]:
    """`10,50,100` -> [10, 50, 100], every one a positive integer; else an error naming the flag."""
    try:
        values = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise ConfigError(f"{flag} {text!r}: expected positive integers separated by commas, e.g. 10,50") from None
    if not values or any(v < 1 for v in values):
        raise ConfigError(f"{flag} {text!r}: expected positive integers separated by commas, e.g. 10,50")
    return values


def add_preset(p: argparse.ArgumentParser, help: str | None = None) -> None:
    p.add_argument(
        "--preset",
        default=DEFAULT_PRESET,
        metavar="NAME",
        type=name_or_file,
        help=help
        or "controller preset: paper (the literal readings), calibrated (the paper's method, "
        "searched), hand_tuned (the same, tuned by hand), announced, robust (beyond the paper: the "
        "stimulus is announced), robust_epuck (robust searched on the real E-puck), or a preset TOML file "
        f"(default: {DEFAULT_PRESET})",
    )


def add_scenario(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--scenario",
        metavar="NAME|FILE.toml",
        type=name_or_file,
        help="scenario: paper (the default), real_board, or a scenario TOML file",
    )


def add_quiet(p: argparse.ArgumentParser, what: str = "no progress bar (or lines, when not on a terminal)") -> None:
    p.add_argument("--quiet", action="store_true", help=what)


def add_jobs(p: argparse.ArgumentParser) -> None:

    p.add_argument("--jobs", type=int, default=default_jobs(), metavar="J", help="runs in parallel (default: cores)")


def add_seeds(p: argparse.ArgumentParser, default: int) -> None:
    p.add_argument(
        "--seeds", type=int, default=default, metavar="N", help=f"seeds per combination (default: {default})"
    )
    p.add_argument("--seed-start", type=int, default=0, metavar="S", help="first seed (default: 0)")


def add_fix(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--fix",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a field held at one value in every run, e.g. run.robots=20 (repeatable)",
    )


def add_transport(p: argparse.ArgumentParser, default: str) -> None:
    p.add_argument(
        "--transport",
        choices=("zenoh", "inproc"),
        default=default,
        help="zenoh: one OS process per robot; inproc: every controller in this process (the same runs, "
        f"bit for bit; for studies) (default: {default})",
    )


def add_run_args(p: argparse.ArgumentParser, out_default: str = "runs/<time>-seed<S>") -> None:
    """The options of a run (run, world, reproduce): the scenario and its fields, the preset, the outputs."""
    p.add_argument("--robots", type=int, metavar="N", help="number of robots (default: the scenario's, 10)")
    p.add_argument("--seed", type=int, metavar="S", help="run seed: initial poses, sensor noise, channel (default: 0)")
    add_preset(p)
    add_scenario(p)
    p.add_argument("--duration", type=float, metavar="SECONDS", help="simulated duration (default: 120)")
    p.add_argument("--loss", type=float, metavar="P", help="per-packet loss probability in [0, 1]")
    p.add_argument("--latency-ms", type=float, metavar="MS", help="channel latency, rounded to whole ticks of 64 ms")
    p.add_argument("--jitter-ms", type=float, metavar="MS", help="std of Gaussian latency jitter")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scenario field (--set rab.bearing_noise_deg=5) or, with the prefix controller., "
        "a preset field (--set controller.pairing.c_star=2); repeatable",
    )
    p.add_argument("--out", type=Path, metavar="DIR", help=f"output directory (default: {out_default})")
    p.add_argument(
        "--mode",
        choices=("lockstep", "realtime"),
        default="lockstep",
        help="lockstep: wait for every robot each tick, deterministic (default); realtime: tick on the "
        "wall clock every dt with the commands that have arrived",
    )
    p.add_argument("--no-record", action="store_true", help="do not write the rerun recording")
    p.add_argument(
        "--robot-view",
        choices=("auto", "on", "off"),
        default="auto",
        help="record what each robot perceived and decided (its neighbours, leader, terms, c): auto is on "
        "up to 20 robots (default: auto)",
    )
    add_controller_arg(p)
    p.add_argument(
        "--from",
        dest="from_summary",
        type=Path,
        metavar="SUMMARY.json",
        help="run again the run this summary.json reports: its scenario, preset and controller as resolved "
        "(the same trajectory, for a lockstep run of the same code); outputs in --out (default: next to "
        "it, -again)",
    )


def run_keywords(args: argparse.Namespace) -> dict[str, Any]:
    """The API's keywords (tools/api.py: run, check_run) from a run's parsed options."""
    return {
        "scenario": args.scenario,
        "preset": args.preset,
        "controller": args.controller,
        "robots": args.robots,
        "seed": args.seed,
        "duration": args.duration,
        "loss": args.loss,
        "latency_ms": args.latency_ms,
        "jitter_ms": args.jitter_ms,
        "set": parse_sets(args.set),
        "out": args.out,
        "record": not args.no_record,
        "robot_view": args.robot_view,
        "transport": args.transport,
        "mode": args.mode,
        "tls": getattr(args, "tls", None),
        "insecure": getattr(args, "insecure", False),
        "progress": not args.quiet,
        "listen": getattr(args, "listen", None),
        "connect": getattr(args, "connect", None),
        "run_id": getattr(args, "run_id", None),
        "zenoh_config": getattr(args, "zenoh_config", None),
        "credentials_dir": getattr(args, "credentials_dir", None),
        "dask": getattr(args, "dask", None),
    }
