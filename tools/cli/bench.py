"""`swarmsplit bench`: how fast the distributed run is against the bare bus, the world's scaling, a study's
throughput, a long run's memory, what the recording costs (tools/bench/)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from swarmsplit.runtime.options import add_flags
from swarmsplit.runtime.processes import default_jobs
from swarmsplit.runtime.typed_toml import ConfigError
from swarmsplit.tools.cli.common import subcommand
from swarmsplit.tools.options import CLI_DEFAULTS, RunOptions, StudyOptions, positive_ints


def add(sub: Any) -> None:
    p = subcommand(
        sub,
        "bench",
        help="measure the distributed run against the bare bus, and the world's scaling",
        description="Lockstep ticks per second, CPU per tick and peak RSS of the world and N agent processes, the "
        "bare-bus floor with the same processes and message sizes, and the world's per-tick cost for large N. "
        "Medians over --repeats. Run it on a quiet machine.",
    )
    p.add_argument("--robots", default="10,50,100", metavar="N,N,...", help="robot counts (default: 10,50,100)")
    p.add_argument("--ticks", type=int, default=300, help="measured ticks per repetition (default: 300)")
    p.add_argument("--warmup", type=int, default=30, help="ticks before measuring (default: 30)")
    p.add_argument("--repeats", type=int, default=3, help="repetitions; medians are reported (default: 3)")
    p.add_argument(
        "--world-scaling",
        default="10,100,1000,3000",
        metavar="N,N,...",
        help="robot counts for the world-alone measurement (default: 10,100,1000,3000)",
    )
    add_flags(p, RunOptions, only=("preset",))
    g = p.add_argument_group("study throughput (--study: instead of the rest)")
    g.add_argument("--study", action="store_true", help="runs of the paper's scenario a sweep gets through a minute")
    g.add_argument("--study-robots", default="10,50", metavar="N,N", help="robot counts (default: 10,50)")
    g.add_argument(
        "--study-runs", default="", metavar="N=K,...", help="runs K of the shorter sweep (default: 10=16,50=4)"
    )
    g.add_argument("--baseline", metavar="COMMIT", help="measure that commit's code beside this code's, alternating")
    add_flags(g, StudyOptions, only=("jobs",))
    g = p.add_argument_group("a long run's memory (--soak: instead of the rest)")
    g.add_argument(
        "--soak",
        action="store_true",
        help="a long realtime run, each process's RSS and anonymous memory (what it allocated) sampled",
    )
    g.add_argument("--soak-robots", type=int, default=50, metavar="N", help="robot processes (default: 50)")
    g.add_argument("--soak-minutes", type=float, default=10.0, metavar="M", help="wall minutes (default: 10)")
    g = p.add_argument_group("recording cost (--recording: instead of the rest)")
    g.add_argument("--recording", action="store_true", help="in-process runs with and without the recording")
    g.add_argument("--recording-robots", default="100", metavar="N,N", help="robot counts (default: 100)")
    g.add_argument("--recording-seconds", type=float, default=30.0, help="simulated seconds per run (default: 30)")
    g.add_argument(
        "--robot-view",
        choices=("auto", "on", "off"),
        default="auto",
        help="the robots' view in the recordings (default: auto, as `swarmsplit run`)",
    )
    g.add_argument("--viewer", action="store_true", help="then time the web viewer opening the last recording")
    g.add_argument("--keep", type=Path, metavar="DIR", help="keep the runs (and recordings) in DIR")
    g.add_argument(
        "--viewer-load",
        nargs="+",
        metavar="RRD",
        help="instead: time the web viewer opening these recordings (load, then a click)",
    )
    g = p.add_argument_group("in-process scale (--scale: instead of the rest)")
    g.add_argument("--scale", action="store_true", help="one in-process run at each N: its rate, cost and memory")
    g.add_argument(
        "--scale-robots", default="100,1000,10000", metavar="N,N", help="robot counts (default: 100,1000,10000)"
    )
    g.add_argument("--scale-seconds", type=float, default=120.0, help="simulated seconds per run (default: 120)")
    p.add_argument("--out", type=Path, default=Path("bench.json"), help="JSON results (default: bench.json)")
    add_flags(p, RunOptions, only=("progress",), defaults=CLI_DEFAULTS)
    p.set_defaults(func=cmd_bench)


def cmd_bench(args: argparse.Namespace) -> int:
    from swarmsplit.tools import api  # the API loads the world; `swarmsplit agent` must not
    from swarmsplit.tools.bench import recording, scale, soak, study, system

    if args.study:
        runs = _study_runs(args.study_runs)
        kw = dict(
            robots=positive_ints(args.study_robots, "--study-robots"),
            runs=runs,
            jobs=args.jobs or default_jobs(),
            repeats=args.repeats,
            preset=args.preset,
            baseline=args.baseline,
        )
        what = f"sweeps of K and 2K runs at N in {kw['robots']}, {args.repeats} repeats, {kw['jobs']} jobs" + (
            f", beside {args.baseline}" if args.baseline else ""
        )
        return _measure(args, "--study", what, api.bench_study, kw, study.format_study)
    if args.recording:
        kw = dict(
            robots=positive_ints(args.recording_robots, "--recording-robots"),
            seconds=args.recording_seconds,
            repeats=args.repeats,
            preset=args.preset,
            robot_view=args.robot_view,
            viewer=args.viewer,
            keep=args.keep,
        )
        what = (
            f"N in {kw['robots']}, {args.recording_seconds:g} s runs, {args.repeats} pairs, robot view "
            f"{args.robot_view}" + (", then the web viewer" if args.viewer else "")
        )
        return _measure(args, "--recording", what, api.bench_recording, kw, recording.format_recording)
    if args.scale:
        kw = dict(
            robots=positive_ints(args.scale_robots, "--scale-robots"), seconds=args.scale_seconds, preset=args.preset
        )
        what = f"one in-process run of {args.scale_seconds:g} s at each N in {kw['robots']}"
        return _measure(args, "--scale", what, api.bench_scale, kw, scale.format_scale)
    if args.soak:
        kw = dict(robots=args.soak_robots, minutes=args.soak_minutes, preset=args.preset)
        what = f"{args.soak_robots} robot processes, {args.soak_minutes:g} min of realtime"
        return _measure(args, "--soak", what, api.bench_soak, kw, soak.format_soak)
    if args.viewer_load:
        return _measure(
            args,
            "--viewer-load",
            "the web viewer on each recording",
            lambda **kw: api.bench_viewer(args.viewer_load, **kw),
            {},
            recording.format_viewer,
        )
    kw = dict(
        robots=positive_ints(args.robots, "--robots"),
        ticks=args.ticks,
        warmup=args.warmup,
        repeats=args.repeats,
        scaling=positive_ints(args.world_scaling, "--world-scaling"),
        preset=args.preset,
    )
    what = (
        f"N in {kw['robots']} x {args.repeats} repeats of {args.ticks} ticks (system and floor), world scaling "
        f"at N in {kw['scaling']}"
    )
    return _measure(args, "", what, api.bench, kw, system.format_report)


def _measure(args: argparse.Namespace, kind: str, what: str, fn: Any, kw: dict[str, Any], fmt: Any) -> int:
    """Check, say what is measured, measure, save to --out, print the report."""
    from swarmsplit.tools.bench.system import save

    name = f"swarmsplit bench{' ' + kind if kind else ''}"
    if args.check:
        fn(**kw, check=True)
        print(f"{name}: check passed; nothing measured")
        return 0
    print(f"{name}: {what}", file=sys.stderr)
    res = fn(**kw, progress=args.progress) if kind != "--viewer-load" else fn()
    save(res, args.out)
    print(fmt(res))
    print(f"saved: {args.out}")
    return 0


def _study_runs(text: str) -> dict[int, int]:
    runs = {}
    for item in filter(None, (x.strip() for x in text.split(","))):
        n, eq, k = item.partition("=")
        try:
            if not eq or int(n) < 1 or int(k) < 1:
                raise ValueError
            runs[int(n)] = int(k)
        except ValueError:
            raise ConfigError(f"--study-runs {text!r}: expected N=K pairs of positive integers") from None
    return runs
