"""`swarmsplit run`, `world` and `reproduce`: one run, the world alone, the paper's experiment reproduced."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from swarmsplit.runtime.options import add_flags, from_args
from swarmsplit.runtime.processes import Exit
from swarmsplit.tools.cli.common import subcommand
from swarmsplit.tools.options import CLI_DEFAULTS, RUN_FLAGS, WORLD_DEFAULTS, WORLD_FLAGS, ReproduceOptions, RunOptions

EPILOG_RUN = """\
examples:
  swarmsplit run                                   the paper's scenario, 10 robot processes, 120 s
  swarmsplit run --robots 20 --seed 3 --loss 0.3   20 robots, 30 % packet loss
  swarmsplit run --set stimulus.t_on=30 --set rab.bearing_noise_deg=5
  swarmsplit view runs/latest                      review it in the rerun viewer

outputs in --out: summary.json (metrics, comms counters, timing), trajectory.npz (true poses),
run.rrd (rerun recording, unless --no-record), agents.log (the robot processes' messages).
exit status: 0 completed, 1 failed (message on stderr), 2 bad input, 130 interrupted (partial outputs kept).
"""

if TYPE_CHECKING:
    from swarmsplit.world.summary import RunSummary


def add(sub: Any) -> None:
    p = subcommand(
        sub,
        "run",
        help="stage one run (world + N robot processes)",
        epilog=EPILOG_RUN,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Start the world and N robot processes on a local zenoh bus, run the scenario in "
        "lockstep, record it, and print a short summary.",
    )
    add_flags(
        p,
        RunOptions,
        only=(*RUN_FLAGS, "transport", "progress", "insecure", "tls", "listen", "dask"),
        defaults=CLI_DEFAULTS,
    )
    p.set_defaults(func=cmd_run, parser=p)

    p = subcommand(
        sub,
        "world",
        help="run the world alone; robots join from this or other hosts with `swarmsplit agent`",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Open the world's zenoh session on --listen, wait for the N robots to join (liveliness), run "
        "the scenario in lockstep and write the same outputs as `swarmsplit run`.",
        epilog="example (two hosts):\n"
        "  host A: swarmsplit world --listen tcp/192.0.2.10:7447 --robots 10 --run-id demo --credentials-dir creds\n"
        "          (copy creds/robot-<i>.json of the robots of host B to host B's creds/)\n"
        "  host B: swarmsplit agent --ids 0-9 --run demo --connect tcp/192.0.2.10:7447 --credentials-dir creds",
    )
    add_flags(
        p,
        RunOptions,
        only=(*RUN_FLAGS, *WORLD_FLAGS),
        defaults=CLI_DEFAULTS | WORLD_DEFAULTS,
        helps={"listen": "endpoint the robots connect to"},
    )
    p.set_defaults(func=cmd_run, transport="zenoh", spawn_agents=False, parser=p)

    p = subcommand(
        sub,
        "reproduce",
        help="reproduce the paper's experiment: a batch of seeds, its split rate, Fig. 4-6 of a run that split",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Run the paper's scenario for a batch of seeds in process and report how many split, with the "
        "95 % Wilson interval; then run the first seed that split again with robot processes (--transport), record "
        "it, and draw the paper's Fig. 4 (trajectories), Fig. 5 (headings) and Fig. 6 (angular velocities) of it, "
        "with a rerun blueprint of the same three panels.",
        epilog="outputs in --out: batch/ (the batch, a sweep), run/ (the run shown: everything `swarmsplit run` "
        "writes, fig4_trajectories.png, fig5_headings.png, fig6_omega.png, reproduce.rbl)",
    )
    add_flags(p, ReproduceOptions, defaults=CLI_DEFAULTS)
    p.set_defaults(func=cmd_reproduce)


def cmd_run(args: argparse.Namespace) -> int:
    from swarmsplit.tools import api  # the API loads the world; `swarmsplit agent` must not

    # the flags typed (an experiment file's values yield to them), planned once: the scenario loaded once
    kw = from_args(RunOptions, args, given=args.parser, always=("progress", "transport", "spawn_agents"))
    plan = api.plan_run(**kw)
    api.check_plan(plan, quick=True)  # a bad preset or output refused before anything is said of the run
    for w in plan.warnings:
        print(f"swarmsplit {args.command}: warning: {w}", file=sys.stderr)
    sc, out, o = plan.scenario, plan.out, plan.options
    if args.check:
        api.check_plan(plan)
        print(
            f"swarmsplit {args.command}: check passed: {sc.run.robots} robots, preset {o.preset}, {sc.ticks} ticks; "
            "nothing started"
        )
        return Exit.OK
    print(
        f"swarmsplit {args.command}: {sc.run.robots} robots, preset {o.preset}, seed {sc.run.seed}, "
        f"{sc.run.duration_s:g} s ({sc.ticks} ticks), transport {o.transport} -> {out}",
        file=sys.stderr,
    )
    result = plan.run()
    print_summary(result.summary, out)
    if result.exit_code != Exit.OK:
        print(f"swarmsplit {args.command}: {result.message}", file=sys.stderr)
    if args.out is None and not args.from_summary:
        latest = api.DEFAULT_RUNS / "latest"
        try:
            if latest.is_symlink() or not latest.exists():
                latest.unlink(missing_ok=True)
                latest.symlink_to(out.name)
        except OSError:
            pass
    return result.exit_code


def _groups(gs: list[list[int]] | None) -> str:
    # the members of each group up to 20 robots; beyond, what a reader can take in: their sizes
    if gs is None or sum(map(len, gs)) <= 20:
        return str(gs)
    sizes = "-".join(str(len(g)) for g in sorted(gs, key=len, reverse=True))
    return f"{len(gs)} group{'s' if len(gs) != 1 else ''} of {sizes} robots"


def _fmt(v: Any, spec: str = ".2f") -> str:
    return "n/a" if v is None else format(v, spec)


def verdict_line(s: RunSummary) -> str:
    """The outcome in one line; where the run did not split, the reason and how often its preset splits there
    (so that a newcomer can tell a method that failed this seed from software that is broken)."""
    from swarmsplit.tools import api  # the API loads the world; `swarmsplit agent` must not
    from swarmsplit.world.metrics import HEADLINE, STRICT

    if s.split:
        strict = [k for k in STRICT if not s.split_checks.get(k, True)]
        also = f" (the project's stricter checks fail: {', '.join(strict)})" if strict else ""
        return f"SPLIT at {_fmt(s.split_time_s, '.1f')} s into {_groups(s.final_groups)}{also}"
    failed = [k for k in HEADLINE if not s.split_checks.get(k, True)]
    line = f"no split ({s.outcome}): {', '.join(failed)}"
    rate = api.measured_rate(s)
    if rate:
        lo, hi = rate["wilson95"]
        line += (
            f"\n  {s.preset} splits {rate['splits']}/{rate['runs']} = {rate['splits'] / rate['runs']:.0%} "
            f"[{lo:.0%}, {hi:.0%}] of held-out runs of this scenario "
            f"(seeds {rate['seeds'][0]}-{rate['seeds'][1]}; docs/results.md): "
            "a run that does not split is not a failure of the software"
        )
    return line


def print_summary(s: RunSummary, out: Path) -> None:
    c = s.comms
    pol = [round(p, 2) for p in s.final_group_polarization]
    pol_text = str(pol) if len(pol) <= 10 else f"{min(pol)}-{max(pol)}"
    lines = [
        f"{'completed' if s.completed else 'NOT completed: ' + s.reason} — {s.ticks} ticks, {s.duration_s:.1f} s "
        f"simulated in {s.wall_s:.1f} s ({s.ticks_per_s:.0f} ticks/s, {s.realtime_factor:.1f}x real time)",
        f"stimulated robots {s.stimulated}; polarization at t_on {_fmt(s.polarization_at_stimulus)}, "
        f"groups at t_on {_groups(s.groups_at_stimulus)}",
        f"final groups {_groups(s.final_groups)} (polarization {pol_text}); least settled robot's mean |w| over "
        f"the last 10 s {s.max_robot_abs_omega_final:.3f} rad/s",
        verdict_line(s) + ("" if s.split or not s.completed else f"\n  why: swarmsplit explain {out}"),
        f"packets sent {c.get('sent')}, delivered {c.get('delivered')}, dropped {c.get('dropped')}; "
        f"missed commands {s.missed_commands}; collisions {s.collisions}",
        f"outputs: {out}/summary.json"
        + (f", {out}/run.rrd  (swarmsplit view {out})" if s.outputs.get("recording") else ""),
    ]
    if s.mode == "realtime" and s.tick_period_error_p99_ms is not None:
        lines.insert(
            1,
            f"realtime: tick-period error p50 {s.tick_period_error_p50_ms:.2f} ms, "
            f"p99 {s.tick_period_error_p99_ms:.2f} ms; late replies {s.late_replies}",
        )
    lines += [f"warning: {w}" for w in s.warnings]
    print("\n".join(lines))


def cmd_reproduce(args: argparse.Namespace) -> int:
    from swarmsplit.tools import api  # the API loads the world; `swarmsplit agent` must not

    kw = from_args(ReproduceOptions, args)
    o = ReproduceOptions(**kw)
    api.reproduce(**kw, check=True)  # every option refused before the line that says what will run
    if args.check:
        print(f"swarmsplit reproduce: check passed: {o.seeds} seeds; nothing started")
        return Exit.OK
    print(
        f"swarmsplit reproduce: {o.seeds} runs of the paper's scenario in process (seeds {o.seed_start}-"
        f"{o.seed_start + o.seeds - 1}), preset {o.preset}, then the first that splits with {o.transport} -> "
        f"{o.out}",
        file=sys.stderr,
    )
    r = api.reproduce(**kw)
    assert r is not None
    lo, hi = r.interval
    print(
        f"split in {r.splits} of {r.runs} runs = {r.rate:.0%} [{lo:.0%}, {hi:.0%}] (95 % Wilson interval; seeds "
        f"{r.seeds[0]}-{r.seeds[1]}, in {r.out / 'batch'})"
    )
    which = (
        f"seed {r.shown_seed}, the first of the {r.runs} that split"
        if r.splits
        else f"seed {r.shown_seed}: none of the {r.runs} split, so the first seed is shown"
    )
    print(f"shown: {which}, run again with {o.transport} in {r.run.out}")
    print_summary(r.run.summary, r.run.out)
    if r.run.exit_code != Exit.OK:
        print(f"swarmsplit reproduce: {r.run.message}", file=sys.stderr)
        return r.run.exit_code
    if r.splits and not r.run.summary.split:  # the same seed, the same code: the runs are bit-identical
        print("swarmsplit reproduce: the run shown did not split as its in-process run did", file=sys.stderr)
        return Exit.FAILED
    print("figures: " + ", ".join(str(f) for f in r.figures))
    print(f"blueprint: {r.run.out / 'reproduce.rbl'}  (rerun {r.run.out / 'run.rrd'} {r.run.out / 'reproduce.rbl'})")
    return Exit.OK
