"""`swarmsplit bench`: how fast the distributed run is against the bare bus, the world's scaling, a study's
throughput, a long run's memory, what the recording costs (tools/bench/)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from swarmsplit.runtime.options import add_flags, from_args
from swarmsplit.runtime.processes import default_jobs
from swarmsplit.tools.cli.common import subcommand
from swarmsplit.tools.options import (
    CLI_DEFAULTS,
    BenchOptions,
    BenchRecordingOptions,
    BenchScaleOptions,
    BenchSoakOptions,
    BenchStudyOptions,
    RunOptions,
)


def add(sub: Any) -> None:
    p = subcommand(
        sub,
        "bench",
        help="measure the distributed run against the bare bus, and the world's scaling",
        description="Lockstep ticks per second, CPU per tick and peak RSS of the world and N agent processes, the "
        "bare-bus floor with the same processes and message sizes, and the world's per-tick cost for large N. "
        "Medians over --repeats. Run it on a quiet machine.",
    )
    add_flags(p, BenchOptions, skip=("progress",))
    g = p.add_argument_group("study throughput (--study: instead of the rest)")
    g.add_argument("--study", action="store_true", help="runs of the paper's scenario a sweep gets through a minute")
    add_flags(g, BenchStudyOptions, only=("robots", "runs", "baseline", "jobs"), prefix="study_")
    g = p.add_argument_group("a long run's memory (--soak: instead of the rest)")
    g.add_argument(
        "--soak",
        action="store_true",
        help="a long realtime run, each process's RSS and anonymous memory (what it allocated) sampled",
    )
    add_flags(g, BenchSoakOptions, only=("robots", "minutes"), prefix="soak_")
    g = p.add_argument_group("recording cost (--recording: instead of the rest)")
    g.add_argument("--recording", action="store_true", help="in-process runs with and without the recording")
    add_flags(g, BenchRecordingOptions, only=("robots", "seconds", "robot_view", "viewer", "keep"), prefix="recording_")
    g.add_argument(
        "--viewer-load",
        nargs="+",
        metavar="RRD",
        help="instead: time the web viewer opening these recordings (load, then a click)",
    )
    g = p.add_argument_group("in-process scale (--scale: instead of the rest)")
    g.add_argument("--scale", action="store_true", help="one in-process run at each N: its rate, cost and memory")
    add_flags(g, BenchScaleOptions, only=("robots", "seconds", "python"), prefix="scale_")
    p.add_argument("--out", type=Path, default=Path("bench.json"), help="JSON results (default: bench.json)")
    add_flags(p, RunOptions, only=("progress",), defaults=CLI_DEFAULTS)
    p.set_defaults(func=cmd_bench)


def cmd_bench(args: argparse.Namespace) -> int:
    from swarmsplit.tools import api  # the API loads the world; `swarmsplit agent` must not
    from swarmsplit.tools.bench import recording, scale, soak, study, system

    modes = (
        ("study", BenchStudyOptions, api.bench_study, study.format_study),
        ("recording", BenchRecordingOptions, api.bench_recording, recording.format_recording),
        ("scale", BenchScaleOptions, api.bench_scale, scale.format_scale),
        ("soak", BenchSoakOptions, api.bench_soak, soak.format_soak),
    )
    for mode, cls, fn, fmt in modes:
        if getattr(args, mode):
            kw = from_args(cls, args, prefix=mode + "_")
            return _measure(args, "--" + mode, describe(mode, cls(**kw)), fn, kw, fmt)
    if args.viewer_load:
        return _measure(
            args,
            "--viewer-load",
            "the web viewer on each recording",
            lambda check=False, **_: api.bench_viewer(args.viewer_load, check=check),
            {},
            recording.format_viewer,
        )
    kw = from_args(BenchOptions, args)
    return _measure(args, "", describe("", BenchOptions(**kw)), api.bench, kw, system.format_report)


def describe(mode: str, o: Any) -> str:
    """What a bench will measure, said before it starts."""
    if mode == "study":
        jobs = o.jobs or default_jobs()
        also = f", beside {o.baseline}" if o.baseline else ""
        return f"sweeps of K and 2K runs at N in {list(o.robots)}, {o.repeats} repeats, {jobs} jobs{also}"
    if mode == "recording":
        return f"N in {list(o.robots)}, {o.seconds:g} s runs, {o.repeats} pairs, robot view {o.robot_view}" + (
            ", then the web viewer" if o.viewer else ""
        )
    if mode == "scale":
        by = f", by {o.python}" if o.python else ""
        return f"one in-process run of {o.seconds:g} s at each N in {list(o.robots)}{by}"
    if mode == "soak":
        return f"{o.robots} robot processes, {o.minutes:g} min of realtime"
    return (
        f"N in {list(o.robots)} x {o.repeats} repeats of {o.ticks} ticks (system and floor), world scaling at N in "
        f"{list(o.scaling)}"
    )


def _measure(args: argparse.Namespace, kind: str, what: str, fn: Any, kw: dict[str, Any], fmt: Any) -> int:
    """Check, say what is measured, measure, save to --out, print the report."""
    from swarmsplit.tools.bench.system import save

    name = f"swarmsplit bench{' ' + kind if kind else ''}"
    fn(**kw, check=True)  # refused before the line that says what will be measured
    if args.check:
        print(f"{name}: check passed; nothing measured")
        return 0
    print(f"{name}: {what}", file=sys.stderr)
    res = fn(**kw)
    save(res, args.out)
    print(fmt(res))
    print(f"saved: {args.out}")
    return 0
