"""The `swarmsplit` command line.

swarmsplit run    stage one run: the world and N robot processes on a zenoh bus
swarmsplit view   open the rerun viewer on a run's recording
swarmsplit agent  run robot processes that join a world (other hosts, or by hand)
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, NoReturn

from agents.process import add_controller_arg, add_controller_args
from support.typed_toml import ConfigError, output_dir, parse_sets
from support.zenoh_session import add_tls_arg
from tools.sweep import default_jobs

EPILOG_RUN = """\
examples:
  swarmsplit run                                   the paper's scenario, 10 robot processes, 120 s
  swarmsplit run --robots 20 --seed 3 --loss 0.3   20 robots, 30 % packet loss
  swarmsplit run --set stimulus.t_on=30 --set rab.bearing_noise_deg=5
  swarmsplit view runs/latest                      review it in the rerun viewer

outputs in --out: summary.json (metrics, comms counters, timing), trajectory.npz (true poses),
run.rrd (rerun recording, unless --no-record), agents.log (the robot processes' messages).
exit status: 0 completed, 1 failed (message on stderr), 130 interrupted (partial outputs kept).
"""


def _add_run_args(p: argparse.ArgumentParser, out_default: str = "runs/<time>-seed<S>") -> None:
    p.add_argument("--robots", type=int, metavar="N", help="number of robots (default: the scenario's, 10)")
    p.add_argument("--seed", type=int, metavar="S", help="run seed: initial poses, sensor noise, channel (default: 0)")
    p.add_argument(
        "--preset",
        default="calibrated",
        metavar="NAME",
        help="controller preset: paper, calibrated, announced (beyond the paper: the stimulus is announced), "
        "or a preset TOML file (default: calibrated)",
    )
    p.add_argument("--scenario", metavar="FILE.toml", help="scenario file (default: the paper's experiment)")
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
        help="record what each robot perceived and decided (its neighbours, leader, terms, c): auto is on up to "
        "20 robots (default: auto)",
    )
    add_controller_arg(p)
    p.add_argument(
        "--from",
        dest="from_summary",
        type=Path,
        metavar="SUMMARY.json",
        help="run again the run this summary.json reports: its scenario, preset and controller as resolved (the "
        "same trajectory, for a lockstep run of the same code); outputs in --out (default: next to it, -again)",
    )


def scenario_from_args(args: argparse.Namespace) -> Any:
    from world.scenario import load_scenario

    overrides = {k: v for k, v in parse_sets(args.set).items() if not k.startswith("controller.")}
    for flag, key in (
        ("robots", "run.robots"),
        ("seed", "run.seed"),
        ("duration", "run.duration_s"),
        ("loss", "channel.loss"),
        ("latency_ms", "channel.latency_ms"),
        ("jitter_ms", "channel.jitter_ms"),
    ):
        value = getattr(args, flag)
        if value is not None:
            overrides[key] = value
    return load_scenario(args.scenario, overrides)


def controller_overrides(args: argparse.Namespace) -> dict[str, Any]:
    """The `--set controller.x=v` items, as preset overrides."""
    sets = parse_sets(args.set)
    return {k.removeprefix("controller."): v for k, v in sets.items() if k.startswith("controller.")}


def controller_overrides_of(items: list[str]) -> dict[str, Any]:
    """`swarmsplit agent --set pairing.c_star=2`: preset fields without the controller. prefix."""
    return parse_sets(items)


def cmd_run(args: argparse.Namespace) -> int:
    from tools.launch import RunRequest, run

    world_only = args.command == "world"
    if getattr(args, "from_summary", None):
        _from_summary(args)
    scenario = scenario_from_args(args)
    controller = controller_overrides(args)
    if args.check:
        return check_run(args, scenario, controller)
    out = args.out or Path("runs") / f"{time.strftime('%Y%m%d-%H%M%S')}-seed{scenario.run.seed}"
    print(
        f"swarmsplit {args.command}: {scenario.run.robots} robots, preset {args.preset}, seed {scenario.run.seed}, "
        f"{scenario.run.duration_s:g} s ({scenario.ticks} ticks), transport {args.transport} -> {out}",
        file=sys.stderr,
    )
    result = run(
        RunRequest(
            scenario=scenario,
            preset=args.preset,
            out=out,
            record=not args.no_record,
            transport=args.transport,
            progress=not args.quiet,
            controller=args.controller,
            controller_overrides=controller,
            spawn_agents=not world_only,
            secure=not args.insecure,
            mode=args.mode,
            credentials_dir=getattr(args, "credentials_dir", None),
            listen=getattr(args, "listen", None),
            connect=getattr(args, "connect", None),
            run_id=getattr(args, "run_id", None),
            zenoh_config=getattr(args, "zenoh_config", None),
            tls_dir=getattr(args, "tls", None),
            robot_view=args.robot_view,
        )
    )
    print_summary(result.summary, out)
    if result.exit_code != 0:
        print(f"swarmsplit {args.command}: {result.message}", file=sys.stderr)
    if args.out is None:
        latest = Path("runs") / "latest"
        try:
            if latest.is_symlink() or not latest.exists():
                latest.unlink(missing_ok=True)
                latest.symlink_to(out.name)
        except OSError:
            pass
    return result.exit_code


def _from_summary(args: argparse.Namespace) -> None:
    """`run --from DIR/summary.json`: the run's own scenario, preset and controller, as they were resolved."""
    from tools.provenance import commit, numerics, replay_files

    if (
        args.scenario
        or args.preset != "calibrated"
        or args.set
        or any(getattr(args, f) is not None for f in ("robots", "seed", "duration", "loss", "latency_ms", "jitter_ms"))
    ):
        raise ConfigError("--from runs a run again as it was: it takes no --scenario, --preset, --set or field flags")
    # beside the run's directory, named for it; a summary in / has no directory to be named for
    made_in = Path(args.from_summary).resolve().parent
    args.out = args.out or (made_in.with_name(made_in.name + "-again") if made_in.name else Path("again"))
    scenario, preset, summary = replay_files(args.from_summary, args.out)
    args.scenario, args.preset = str(scenario), str(preset)
    args.controller = summary.get("controller", args.controller)
    made = summary.get("provenance") or {}
    was = made.get("commit")
    if was and was != commit()["commit"]:
        print(f"swarmsplit run --from: that run was made at commit {was[:12]}, this code is another: the run may "
              "differ", file=sys.stderr)  # fmt: skip
    here = numerics()
    if made.get("numerics") and made["numerics"] != here:
        print(f"swarmsplit run --from: that run was made on {made['numerics']}, this machine is {here}: the "
              "run may differ in the last bits and so in its outcome", file=sys.stderr)  # fmt: skip
    if summary.get("mode") == "realtime":
        print("swarmsplit run --from: that run ticked in real time, which no run repeats exactly", file=sys.stderr)


def print_summary(s: dict[str, Any], out: Path) -> None:
    def fmt(v: Any, spec: str = ".2f") -> str:
        return "n/a" if v is None else format(v, spec)

    def groups(gs: list[list[int]] | None) -> str:
        # the members of each group up to 20 robots; beyond, what a reader can take in: their sizes
        if gs is None or sum(map(len, gs)) <= 20:
            return str(gs)
        sizes = "-".join(str(len(g)) for g in sorted(gs, key=len, reverse=True))
        return f"{len(gs)} group{'s' if len(gs) != 1 else ''} of {sizes} robots"

    c = s["comms"]
    pol = [round(p, 2) for p in s["final_group_polarization"]]
    pol_text = str(pol) if len(pol) <= 10 else f"{min(pol)}-{max(pol)}"
    lines = [
        f"{'completed' if s['completed'] else 'NOT completed: ' + s['reason']} — "
        f"{s['ticks']} ticks, {s['duration_s']:.1f} s simulated in {s['wall_s']:.1f} s "
        f"({s['ticks_per_s']:.0f} ticks/s, {s['realtime_factor']:.1f}x real time)",
        f"stimulated robots {s['stimulated']}; polarization at t_on {fmt(s['polarization_at_stimulus'])}, "
        f"groups at t_on {groups(s['groups_at_stimulus'])}",
        f"final groups {groups(s['final_groups'])} (polarization {pol_text}); "
        f"split {'YES' if s['split'] else 'no'} (time {fmt(s['split_time_s'], '.1f')} s); "
        f"mean |w| last 10 s {s['mean_abs_omega_final']:.3f} rad/s",
        f"packets sent {c['sent']}, delivered {c['delivered']}, dropped {c['dropped']}; "
        f"missed commands {s['missed_commands']}; collisions {s['collisions']}",
        f"outputs: {out}/summary.json"
        + (f", {out}/run.rrd  (swarmsplit view {out})" if s["outputs"]["recording"] else ""),
    ]
    if s.get("mode") == "realtime" and "tick_period_error_p99_ms" in s:
        lines.insert(
            1,
            f"realtime: tick-period error p50 {s['tick_period_error_p50_ms']:.2f} ms, "
            f"p99 {s['tick_period_error_p99_ms']:.2f} ms; late replies {s['late_replies']}",
        )
    if not s["split"]:
        failed = [k for k, ok in s["split_checks"].items() if not ok]
        lines.insert(3, f"split criteria not met ({s['outcome']}): {', '.join(failed)}")
    lines += [f"warning: {w}" for w in s.get("warnings", [])]
    print("\n".join(lines))


def cmd_reproduce(args: argparse.Namespace) -> int:
    from tools.figures import make_figures
    from tools.launch import RunRequest, run
    from world.recording import save_paper_blueprint

    scenario = scenario_from_args(args)
    controller = controller_overrides(args)
    if args.check:
        return check_run(args, scenario, controller)
    out = args.out
    print(
        f"swarmsplit reproduce: the paper's scenario, {scenario.run.robots} robot processes, preset {args.preset}, "
        f"seed {scenario.run.seed} -> {out}",
        file=sys.stderr,
    )
    result = run(
        RunRequest(scenario=scenario, preset=args.preset, out=out, record=not args.no_record,
                   transport=args.transport, progress=not args.quiet, controller=args.controller,
                   controller_overrides=controller, mode=args.mode, robot_view=args.robot_view)
    )  # fmt: skip
    print_summary(result.summary, out)
    if result.exit_code != 0:
        print(f"swarmsplit reproduce: {result.message}", file=sys.stderr)
        return result.exit_code
    figures = make_figures(out)
    blueprint = out / "reproduce.rbl"
    save_paper_blueprint(blueprint)
    print("figures: " + ", ".join(str(f) for f in figures))
    print(f"blueprint: {blueprint}  (rerun {out / 'run.rrd'} {blueprint})")
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    from tools.sweep import SweepRequest, cells_of, format_table, parse_grid, sweep, validate

    grid = parse_grid(args.set)  # no --set: one combination (the --fix values), many seeds
    req = SweepRequest(
        out=args.out, grid=grid, seeds=args.seeds, seed_start=args.seed_start, jobs=args.jobs, preset=args.preset,
        scenario=args.scenario, fixed=parse_sets(args.fix), transport=args.transport, record=args.record,
        progress=not args.quiet, controller=args.controller, dask=args.dask,
    )  # fmt: skip
    if not (1 <= args.seeds <= MAX_SEEDS and 1 <= args.jobs <= 4096 and 0 <= args.seed_start <= 2**32 - 1):
        raise ConfigError(f"--seeds takes 1 to {MAX_SEEDS}, --jobs 1 to 4096, --seed-start 0 to 2^32 - 1")
    if args.check:
        validate(req)
        print(f"swarmsplit sweep: check passed: {len(cells_of(req))} runs; nothing started")
        return 0
    where = f"the Dask cluster at {args.dask}" if args.dask else f"{args.jobs} jobs"
    print(f"swarmsplit sweep: {len(cells_of(req))} runs ({len(cells_of(req)) // max(1, args.seeds)} combinations "
          f"x {args.seeds} seeds), {where}, transport {args.transport} -> {args.out}", file=sys.stderr)  # fmt: skip
    try:
        _rows, agg, failed = sweep(req)
    except KeyboardInterrupt:
        print("swarmsplit sweep: interrupted; finished runs are kept, rerun the command to resume", file=sys.stderr)
        return 130
    print(format_table(agg, list(grid)))
    print(
        f"results: {args.out}/results.csv, {args.out}/aggregate.csv, {args.out}/aggregate.md"
        + (f", {args.out}/*.png" if 1 <= len(grid) <= 2 else "")
    )
    if failed:
        print(f"swarmsplit sweep: {failed} runs failed; rerun the same command to retry them", file=sys.stderr)
        return 1
    return 0


def cmd_ablate(args: argparse.Namespace) -> int:
    from tools.ablate import AblationRequest, ablate, variants

    if not (1 <= args.seeds <= MAX_SEEDS and 1 <= args.jobs <= 4096 and 0 <= args.seed_start <= 2**32 - 1):
        raise ConfigError(f"--seeds takes 1 to {MAX_SEEDS}, --jobs 1 to 4096, --seed-start 0 to 2^32 - 1")
    req = AblationRequest(out=args.out, preset=args.preset, against=args.against, scenario=args.scenario,
                          fixed=parse_sets(args.fix), seeds=args.seeds, seed_start=args.seed_start, jobs=args.jobs,
                          progress=not args.quiet, dask=args.dask)  # fmt: skip
    if args.check:
        from tools.sweep import SweepRequest, validate

        output_dir(args.out, create=False)
        import tempfile

        with tempfile.TemporaryDirectory() as tmp:
            vs = variants(AblationRequest(out=Path(tmp), preset=args.preset, against=args.against))
            validate(SweepRequest(out=Path(tmp), grid={"preset": [str(v.path) for v in vs if v.path]}, seeds=1,
                                  scenario=args.scenario, fixed=req.fixed))  # fmt: skip
        print(f"swarmsplit ablate: check passed: {len(vs)} variants x {args.seeds} seeds; nothing run")
        return 0
    table = ablate(req)
    print((args.out / "ablation.md").read_text())
    print(f"results: {args.out}/ablation.md, {args.out}/ablation.csv, {args.out}/variants/ ({len(table)} variants)")
    return 0


def cmd_certs(args: argparse.Namespace) -> int:
    from support.tls import make_certificates

    if args.days < 1:
        raise ConfigError(f"--days: expected a positive number of days, got {args.days}")
    if args.check:
        import shutil

        if not args.host:
            raise ConfigError("--host: give at least one address or name the robots will connect to")
        if shutil.which("openssl") is None:
            raise ConfigError("swarmsplit certs needs the openssl command: apt-get install openssl")
        print(f"swarmsplit certs: check passed: would write {args.dir}/ca.pem, world.pem and their keys")
        return 0
    files = make_certificates(args.dir, args.host, days=args.days)
    print("wrote " + ", ".join(map(str, files)) + f"\nworld: --listen tls/{args.host[0]}:7447 --tls {args.dir}; "
          f"robots: --connect tls/{args.host[0]}:7447 --tls DIR holding a copy of {files[0]}")  # fmt: skip
    return 0


def cmd_table(args: argparse.Namespace) -> int:
    from tools.sweep import combined_table

    print(combined_table([Path(d) for d in args.dirs]))
    return 0


def cmd_optimize(args: argparse.Namespace) -> int:
    from tools.optimize import StudyRequest, check, optimize, params_from_toml, parse_condition, parse_param

    params = [parse_param(t) for t in args.param] + (params_from_toml(args.params) if args.params else [])
    for flag in ("seeds", "trials", "jobs", "holdout"):
        if not 1 <= getattr(args, flag) <= MAX_SEEDS:
            raise ConfigError(f"--{flag}: expected an integer from 1 to {MAX_SEEDS}, got {getattr(args, flag)}")
    req = StudyRequest(out=args.out, params=params, preset=args.preset, scenario=args.scenario,
                       controller=args.controller, fixed=parse_sets(args.fix), seeds=args.seeds,
                       seed_start=args.seed_start, holdout=args.holdout, holdout_start=args.holdout_start,
                       trials=args.trials, jobs=args.jobs, sampler=args.sampler, progress=not args.quiet,
                       conditions=[parse_condition(t) for t in args.condition],
                       stages=positive_ints(args.stages, "--stages") if args.stages else [])  # fmt: skip
    if args.seed_start < 0 or args.holdout_start < 0:
        raise ConfigError("--seed-start and --holdout-start take integers >= 0")
    if args.check:
        check(req)
        print(f"swarmsplit optimize: check passed: {len(params)} fields; nothing run")
        return 0
    conds = f" under {len(req.conditions)} conditions" if req.conditions else ""
    print(f"swarmsplit optimize: {len(params)} fields, {args.trials} trials x {args.seeds} seeds{conds}, then the "
          f"best on {args.holdout} held-out seeds; {args.jobs} jobs -> {args.out}", file=sys.stderr)  # fmt: skip
    try:
        report = optimize(req)
    except KeyboardInterrupt:
        print("swarmsplit optimize: interrupted; rerun the same command to resume the study", file=sys.stderr)
        return 130
    print((args.out / "report.md").read_text())
    hb = report["holdout_best"]
    print(f"best on held-out seeds: {hb['splits']}/{hb['runs']}; preset: {args.out / 'best.toml'}")
    return 0


def _add_optimize_parser(sub: Any) -> None:
    p = sub.add_parser(
        "optimize",
        help="search preset fields for the highest split rate (Optuna), resumable",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Search the given fields for the highest split rate: each trial runs every seed of the search "
        "set and is scored by the 95 % Wilson lower bound of its split rate; the best trial is then run on held-out "
        "seeds. The study is kept in OUT/study.db: the same command again resumes it.",
        epilog="examples:\n"
        "  swarmsplit optimize --out studies/opt --preset announced --scenario real_board --seeds 20 --trials 40 \\\n"
        "      --param controller.weights.alpha=float:1:12 --param controller.perception.track_headings=bool \\\n"
        "      --param controller.pairing.relative_window_ticks=int:2:8 \\\n"
        "      --param controller.pairing.c_star=float:0.3:3:log\n"
        "  swarmsplit optimize --out studies/opt2 --params space.toml --trials 60\n"
        "  swarmsplit optimize --out studies/opt3 --params space.toml --condition board:scenario=real_board \\\n"
        "      --condition lossy:channel.loss=0.3 --condition late:channel.latency_ms=256 --condition clean:\n"
        "a field: KEY=float:LO:HI[:log], int:LO:HI[:log], choice:A,B,... or bool; controller.x.y for a preset field.\n"
        'space.toml: [params] "controller.weights.alpha" = {kind = "float", low = 1, high = 12}\n'
        "outputs: report.md, report.json, best.toml (a preset), trials.csv, study.db, cells/ (every run's summary)\n"
        'needs Optuna: pip install -e ".[optimize]"',
    )
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="study directory (resumable)")
    p.add_argument("--param", action="append", default=[], metavar="KEY=SPEC", help="a field to search (repeatable)")
    p.add_argument("--params", metavar="FILE.toml", help="fields to search, as a [params] table")
    p.add_argument("--preset", default="calibrated", help="the preset the trials change (default: calibrated)")
    p.add_argument("--scenario", metavar="NAME|FILE.toml", help="scenario (default: the paper's)")
    p.add_argument("--fix", action="append", default=[], metavar="KEY=VALUE", help="a field held in every run")
    p.add_argument("--condition", action="append", default=[], metavar="NAME:[scenario=S,]KEY=VALUE,...",
                   help="run every trial under this condition too (repeatable): the score pools the splits of all, "
                   "the report gives each")  # fmt: skip
    p.add_argument("--seeds", type=int, default=20, help="seeds a trial runs (default: 20)")
    p.add_argument("--seed-start", type=int, default=0, help="first search seed (default: 0)")
    p.add_argument("--holdout", type=int, default=50, help="held-out seeds for the final report (default: 50)")
    p.add_argument("--holdout-start", type=int, default=1000, help="first held-out seed (default: 1000)")
    p.add_argument("--trials", type=int, default=40, help="trials in all, counting those already done (default: 40)")
    p.add_argument("--jobs", type=int, default=default_jobs(), help="runs in parallel (default: cores)")
    p.add_argument("--sampler", choices=("tpe", "cmaes"), default="tpe", help="Optuna's sampler (default: tpe)")
    p.add_argument("--stages", metavar="N,N,...", help="seeds after which a trial that cannot beat the best is "
                   "pruned, e.g. 10,30 (default: none, every trial runs every seed)")  # fmt: skip
    add_controller_arg(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_optimize)


def cmd_bench(args: argparse.Namespace) -> int:
    from tools.bench import format_report, run_bench, save

    if args.study:
        return _bench_study(args)
    if args.recording:
        return _bench_recording(args)
    if args.soak:
        from tools.bench import save
        from tools.bench_soak import format_soak, soak

        if not (1 <= args.soak_robots <= 5000 and 0 < args.soak_minutes <= 24 * 60):
            raise ConfigError("--soak-robots takes 1 to 5000, --soak-minutes a time > 0 (up to a day)")
        if args.check:
            print("swarmsplit bench --soak: check passed; nothing run")
            return 0
        print(f"swarmsplit bench --soak: {args.soak_robots} robot processes, {args.soak_minutes:g} min of realtime",
              file=sys.stderr)  # fmt: skip
        res = soak(robots=args.soak_robots, minutes=args.soak_minutes, preset=args.preset, progress=not args.quiet)
        save(res, args.out)
        print(format_soak(res))
        print(f"saved: {args.out}")
        return 0
    if args.viewer_load:
        from tools.bench import save
        from tools.bench_recording import format_viewer, viewer_bench

        missing = [p for p in args.viewer_load if not Path(p).is_file()]
        if missing:
            raise ConfigError(f"--viewer-load {missing[0]}: no such recording")
        if args.check:
            print("swarmsplit bench --viewer-load: check passed; nothing measured")
            return 0
        res = viewer_bench([Path(p) for p in args.viewer_load])
        save(res, args.out)
        print(format_viewer(res))
        return 0

    robots = positive_ints(args.robots, "--robots")
    scaling = positive_ints(args.world_scaling, "--world-scaling")
    if args.ticks < 1 or args.repeats < 1 or args.warmup < 0:
        raise ConfigError("--ticks and --repeats take positive integers, --warmup one >= 0")
    if args.check:
        print("swarmsplit bench: check passed; nothing measured")
        return 0
    print(f"swarmsplit bench: N in {robots} x {args.repeats} repeats of {args.ticks} ticks (system and floor), "
          f"world scaling at N in {scaling}", file=sys.stderr)  # fmt: skip
    res = run_bench(robots=robots, ticks=args.ticks, warmup=args.warmup, repeats=args.repeats, scaling=scaling,
                    preset=args.preset, progress=not args.quiet)  # fmt: skip
    save(res, args.out)
    print(format_report(res))
    print(f"saved: {args.out}")
    return 0


def _bench_recording(args: argparse.Namespace) -> int:
    from tools.bench import save
    from tools.bench_recording import format_recording, recording_bench

    robots = positive_ints(args.recording_robots, "--recording-robots")
    if args.repeats < 1 or not 0 < args.recording_seconds <= 1e5:
        raise ConfigError("--repeats takes a positive integer, --recording-seconds a time > 0 (up to 1e5)")
    if args.check:
        print("swarmsplit bench --recording: check passed; nothing measured")
        return 0
    print(f"swarmsplit bench --recording: N in {robots}, {args.recording_seconds:g} s runs, {args.repeats} pairs, "
          f"robot view {args.robot_view}"
          + (", then the web viewer" if args.viewer else ""), file=sys.stderr)  # fmt: skip
    res = recording_bench(robots=robots, seconds=args.recording_seconds, repeats=args.repeats, preset=args.preset,
                          robot_view=args.robot_view, viewer=args.viewer, keep=args.keep,
                          progress=not args.quiet)  # fmt: skip
    save(res, args.out)
    print(format_recording(res))
    print(f"saved: {args.out}")
    return 0


def _bench_study(args: argparse.Namespace) -> int:
    from tools.bench import save
    from tools.bench_study import format_study, study_bench

    robots = positive_ints(args.study_robots, "--study-robots")
    runs = {10: 16, 50: 4}
    for item in filter(None, (x.strip() for x in args.study_runs.split(","))):
        n, eq, k = item.partition("=")
        try:
            if not eq or int(n) < 1 or int(k) < 1:
                raise ValueError
            runs[int(n)] = int(k)
        except ValueError:
            raise ConfigError(f"--study-runs {args.study_runs!r}: expected N=K pairs of positive integers") from None
    if args.repeats < 1 or args.jobs < 1:
        raise ConfigError("--repeats and --jobs take positive integers")
    runs = {n: runs.get(n, max(2, 160 // n)) for n in robots}
    if args.check:
        print("swarmsplit bench --study: check passed; nothing measured")
        return 0
    print(
        f"swarmsplit bench --study: sweeps of K and 2K runs at N in {robots} (K = {runs}), {args.repeats} "
        f"repeats, {args.jobs} jobs" + (f", beside {args.baseline}" if args.baseline else ""),
        file=sys.stderr,
    )
    res = study_bench(robots=robots, runs=runs, jobs=args.jobs, repeats=args.repeats, preset=args.preset,
                      baseline=args.baseline, progress=not args.quiet)  # fmt: skip
    save(res, args.out)
    print(format_study(res))
    print(f"saved: {args.out}")
    return 0


def cmd_view(args: argparse.Namespace) -> int:
    import tempfile

    from tools.viewer import rerun_command

    with tempfile.TemporaryDirectory(prefix="swarmsplit-view-") as tmp:
        if len(args.dirs) > 1:  # several runs: one recording with them side by side
            from tools.compare import compare_recording

            rrd, extra = compare_recording([Path(d) for d in args.dirs], Path(tmp) / "compare.rrd"), []
            end = max(_run_end(Path(d)) or 0.0 for d in args.dirs)
        else:
            path = Path(args.dirs[0])
            rrd = path / "run.rrd" if path.is_dir() else path
            if not rrd.exists():
                raise ConfigError(f"{rrd}: no recording (was the run made with --no-record?)")
            extra = [rrd.parent / "reproduce.rbl"] if (rrd.parent / "reproduce.rbl").exists() else []
            end = _run_end(rrd.parent)
        if args.check:
            print(f"swarmsplit view: check passed: {rrd}; nothing opened")
            return 0
        if args.screenshot:
            return _screenshot(rrd, extra, args.screenshot, end, robots=_robots(args.dirs), tmp=Path(tmp))
        cmd = rerun_command()
        if args.web:
            cmd += ["--serve-web", "--bind", "127.0.0.1", "--web-viewer-port", str(args.port)]
        cmd += [str(rrd), *map(str, extra)]
        print(" ".join(cmd), file=sys.stderr)
        if args.web:
            print(f"open http://127.0.0.1:{args.port}/ (Ctrl-C to stop)", file=sys.stderr)
        try:
            return subprocess.call(cmd)
        except KeyboardInterrupt:
            return 130


def _run_end(run_dir: Path) -> float | None:
    """The simulated time of a run's last tick, from its summary (None without one)."""
    try:
        return float(json.loads((run_dir / "summary.json").read_text())["duration_s"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _robots(dirs: list[str]) -> int:
    for d in dirs:
        try:
            return int(json.loads((Path(d) / "summary.json").read_text())["robots"])
        except (OSError, ValueError, KeyError, TypeError):
            continue
    return 1


def _screenshot(rrd: Path, extra: list[Path], png: Path, end: float | None, *, robots: int, tmp: Path) -> int:
    """The web viewer on loopback, its time cursor at the run's end (every trail drawn), screenshot by headless
    Chromium; an error naming what to install when the browser or playwright is missing."""
    import importlib.util

    from tools.viewer import find_chromium, paper_panels_drawn, screenshot, serve_web, without_robot_view
    from world.recording import save_paper_blueprint

    if importlib.util.find_spec("playwright") is None:
        raise ConfigError('--screenshot drives a browser with playwright: pip install -e ".[view]"')
    if find_chromium() is None:
        raise ConfigError("--screenshot needs Debian's chromium: apt-get install chromium")
    if rrd.name != "compare.rrd":  # one run: the paper's three panels, whatever the recording's blueprint
        extra = [tmp / "paper.rbl"]
        save_paper_blueprint(extra[0])
        rrd = without_robot_view(rrd, robots, tmp / "paper.rrd")
    with serve_web(rrd, *extra) as viewer:
        url = viewer.url + (f"#when=sim_time@{max(0.0, end - 0.01):.3f}s" if end else "")
        # settled: drawn and unchanged a second later, so the whole recording has streamed in
        ready = lambda im: paper_panels_drawn(im, robots)  # noqa: E731
        _title, image = screenshot(url, png, ready=ready, timeout_s=120.0, settle=True)
    ok = paper_panels_drawn(image, robots)
    print(f"screenshot: {png}" + ("" if ok else " (the panels did not all appear before the timeout)"))
    return 0 if ok else 1


def cmd_agent(args: argparse.Namespace) -> int:
    from agents.process import main as agent_main

    ids = _parse_ids(args.ids) if args.ids else [args.id]
    passthrough = ["--run", args.run, "--preset", args.preset, "--controller", args.controller, "--mode", args.mode]
    passthrough += [f"--set={item}" for item in args.set]
    for e in args.connect:
        passthrough += ["--connect", e]
    if args.zenoh_config:
        passthrough += ["--zenoh-config", args.zenoh_config]
    if args.tls:
        passthrough += ["--tls", str(args.tls)]
    passthrough += ["--world-timeout-s", str(args.world_timeout_s), "--idle-timeout-s", str(args.idle_timeout_s)]

    def creds(i: int) -> list[str]:
        return ["--credentials", str(args.credentials_dir / f"robot-{i}.json")] if args.credentials_dir else []

    if args.world_timeout_s <= 0 or args.idle_timeout_s <= 0:
        raise ConfigError("--world-timeout-s and --idle-timeout-s take a time > 0")
    if args.check:
        from agents.interface import controller_factory
        from support.security import load_credentials
        from support.zenoh_session import make_config

        controller_factory(args.controller, args.preset, controller_overrides_of(args.set))(ids[0])
        make_config(mode=args.mode, connect=args.connect, config_file=args.zenoh_config, tls_dir=args.tls)
        for i in ids if args.credentials_dir else []:
            try:
                load_credentials(args.credentials_dir / f"robot-{i}.json")
            except ValueError as exc:
                raise ConfigError(f"--credentials-dir: {exc}") from None
        print(f"swarmsplit agent: check passed: robots {ids[0]}-{ids[-1]}; nothing started")
        return 0

    if len(ids) == 1:
        return agent_main(["--id", str(ids[0]), *passthrough, *creds(ids[0])])
    from tools.launch import stop_processes

    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "agents.process", "--id", str(i), *passthrough, *creds(i), "--exit-with-parent"]
        )
        for i in ids
    ]
    try:
        codes = [p.wait() for p in procs]
    except KeyboardInterrupt:
        stop_processes(procs)
        return 130
    return max(codes, default=0)


def _parse_ids(text: str) -> list[int]:
    ids: list[int] = []
    for part in text.split(","):
        lo, sep, hi = part.partition("-")
        try:
            ids.extend(range(int(lo), int(hi) + 1) if sep else [int(lo)])
        except ValueError:
            raise ConfigError(f"--ids {text!r}: expected ids like 0-4 or 0,2,5") from None
    return ids


def _add_ablate_parser(sub: Any) -> None:
    p = sub.add_parser(
        "ablate",
        help="what each field in which two presets differ is worth: each alone, both ways, one sweep",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="For every field whose value differs between --preset and --against: --preset with that "
        "field reverted, and --against with it added, each alone, beside the two presets themselves; one sweep "
        "over the same seeds, resumable, and one table of split rates with their 95 % Wilson intervals and each "
        "variant's change from its baseline.",
        epilog="examples:\n"
        "  swarmsplit ablate --out studies/ablate/calibrated --preset calibrated --against paper --seeds 50\n"
        "  swarmsplit ablate --out studies/ablate/announced --preset announced --against calibrated \\\n"
        "      --scenario real_board --seeds 50\n"
        "outputs: ablation.md, ablation.csv, variants/*.toml (each variant a preset), the sweep's files and cells/",
    )
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="ablation directory (resumable)")
    p.add_argument("--preset", default="calibrated", help="the preset whose fields are reverted (default: calibrated)")
    p.add_argument("--against", default="paper", help="the preset they are reverted to (default: paper)")
    p.add_argument("--scenario", metavar="NAME|FILE.toml", help="scenario (default: the paper's)")
    p.add_argument("--fix", action="append", default=[], metavar="KEY=VALUE", help="a scenario field held in every run")
    p.add_argument("--seeds", type=int, default=50, metavar="N", help="seeds per variant (default: 50)")
    p.add_argument("--seed-start", type=int, default=0, metavar="S", help="first seed (default: 0)")
    p.add_argument("--jobs", type=int, default=default_jobs(), metavar="J", help="runs in parallel (default: cores)")
    p.add_argument("--dask", metavar="ADDRESS", help="run on an existing Dask cluster (as sweep --dask)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_ablate)


def _add_sweep_parser(sub: Any) -> None:
    p = sub.add_parser(
        "sweep",
        help="grid of runs over any field x seeds, in parallel, resumable",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Run every combination of the --set values for each seed. Finished runs are kept in "
        "OUT/cells and never rerun: run the same command again to resume.",
        epilog="examples:\n"
        "  swarmsplit sweep --out sweeps/loss --set channel.loss=0,0.3,0.5 --seeds 20\n"
        "  swarmsplit sweep --out sweeps/cstar --set controller.pairing.c_star=1,2,3,4 --seeds 10 --jobs 2\n"
        "  swarmsplit sweep --out sweeps/angles --set 'stimulus.vectors=[[5,2.9],[5,-2.9]],[[2.9,5],[2.9,-5]]'\n"
        "outputs: results.csv (one row per run), aggregate.csv and aggregate.md (split rate with 95 % Wilson "
        "interval per combination), cells/<id>/summary.json; for 1-2 varied fields (besides preset) PNG plots of the "
        "split rate, split time, final polarization and final mean abs(w)",
    )
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="sweep directory (resumable)")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=V1,V2,...",
        help="a field and its values: a scenario field, or a preset field with the prefix controller. "
        "(repeatable: the grid is their product)",
    )
    p.add_argument(
        "--fix",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a field held at one value in every run, e.g. run.robots=20 (repeatable)",
    )
    p.add_argument("--seeds", type=int, default=10, metavar="N", help="seeds per combination (default: 10)")
    p.add_argument("--seed-start", type=int, default=0, metavar="S", help="first seed (default: 0)")
    p.add_argument("--jobs", type=int, default=default_jobs(), metavar="J", help="runs in parallel (default: cores)")
    p.add_argument("--preset", default="calibrated", help="controller preset (default: calibrated)")
    p.add_argument("--scenario", metavar="FILE.toml", help="scenario file (default: the paper's experiment)")
    p.add_argument(
        "--transport",
        choices=("inproc", "zenoh"),
        default="inproc",
        help="inproc (default, fast; the tests prove it identical to zenoh) or zenoh (real processes)",
    )
    p.add_argument("--record", action="store_true", help="keep a rerun recording and trajectory of every run")
    p.add_argument(
        "--dask",
        metavar="ADDRESS",
        help="run the cells on an existing Dask distributed cluster, e.g. tcp://scheduler:8786 (workers need "
        'this package installed; pip install -e ".[dask]" here); default: local worker processes',
    )
    add_controller_arg(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_sweep)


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


def check_run(args: argparse.Namespace, scenario: Any, controller: dict[str, Any]) -> int:
    """--check for run, world and reproduce: the preset builds a controller, the robots can be placed, the bus
    configuration loads; nothing is started."""
    from agents.interface import controller_factory
    from world.sim import World

    controller_factory(args.controller, args.preset, controller)(0)
    World(scenario)  # the initial placement (init.square_m) and every model's tables
    output_dir(args.out or Path("runs"), create=False)
    if getattr(args, "transport", "zenoh") == "zenoh":
        from support.zenoh_session import make_config

        listen = getattr(args, "listen", None)
        connect = getattr(args, "connect", None)
        make_config(mode="client" if connect else "router", connect=[connect] if connect else [],
                    listen=[listen] if listen and not connect else [], config_file=getattr(args, "zenoh_config", None),
                    tls_dir=getattr(args, "tls", None))  # fmt: skip
    print(f"swarmsplit {args.command}: check passed: {scenario.run.robots} robots, preset {args.preset}, "
          f"{scenario.ticks} ticks; nothing started")  # fmt: skip
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="swarmsplit",
        description="Flock splitting of E-puck robots by self-organized pairing: every robot its own process "
        "on a zenoh bus, one world process, every run recorded with rerun.",
    )
    parser.add_argument("--check", action="store_true",
                        help="check every option and file of the command; start nothing")  # fmt: skip
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser(
        "run",
        help="stage one run (world + N robot processes)",
        epilog=EPILOG_RUN,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Start the world and N robot processes on a local zenoh bus, run the scenario "
        "in lockstep, record it, and print a short summary.",
    )
    _add_run_args(p)
    p.add_argument(
        "--transport",
        choices=("zenoh", "inproc"),
        default="zenoh",
        help="zenoh: one OS process per robot (default); inproc: all controllers in this process "
        "(same results, for quick studies)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument(
        "--insecure",
        action="store_true",
        help="no per-robot credentials or access control on the bus (default: both on)",
    )
    add_tls_arg(p)
    p.set_defaults(func=cmd_run)
    p = sub.add_parser(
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
    _add_run_args(p)
    p.add_argument(
        "--listen",
        default="tcp/127.0.0.1:7447",
        metavar="ENDPOINT",
        help="endpoint the robots connect to (default: tcp/127.0.0.1:7447)",
    )
    p.add_argument(
        "--connect",
        metavar="ENDPOINT",
        help="join an existing zenoh router (e.g. zenohd) instead of being the router; the robots connect "
        "to it too, and its configuration does authentication and access control",
    )
    p.add_argument("--run-id", metavar="RUN", help="run id the robots must be given (default: random, printed)")
    p.add_argument("--zenoh-config", metavar="FILE.json5", help="a full zenoh configuration for the world's session")
    p.add_argument(
        "--credentials-dir",
        type=Path,
        metavar="DIR",
        help="the run's credentials (world.json, robot-<i>.json; generated if missing, mode 0600); copy "
        "robot-<i>.json to the host of robot i (default: a private temporary directory)",
    )
    p.add_argument("--insecure", action="store_true", help="no credentials or access control (trusted networks)")
    add_tls_arg(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_run, transport="zenoh")

    from tools import netproxy

    p = sub.add_parser("netproxy", help="a TCP proxy that adds delay, jitter and loss (a WAN on one machine)",
                       description=netproxy.DESCRIPTION)  # fmt: skip
    netproxy.add_args(p)
    p.set_defaults(func=netproxy.run)

    p = sub.add_parser(
        "certs",
        help="make a certificate authority and the world's certificate for --tls",
        description="Write DIR/ca.pem and DIR/ca-key.pem (a new authority) and DIR/world.pem and DIR/world-key.pem "
        "(the world's certificate for the given addresses) with openssl. The world's host needs all four (keep "
        "ca-key.pem private, or delete it); each robot's host needs ca.pem only.",
        epilog="example: swarmsplit certs tls --host 192.0.2.10 && swarmsplit world --listen tls/192.0.2.10:7447 "
        "--tls tls ...",
    )
    p.add_argument("dir", type=Path, metavar="DIR", help="where to write the four files")
    p.add_argument("--host", action="append", default=[], metavar="ADDRESS",
                   help="an IP address or host name the robots connect to (repeatable)")  # fmt: skip
    p.add_argument("--days", type=int, default=365, help="validity (default: 365)")
    p.set_defaults(func=cmd_certs)

    _add_sweep_parser(sub)
    _add_ablate_parser(sub)
    p = sub.add_parser(
        "table",
        help="one markdown table of several sweeps",
        description="Read the finished runs of several sweep directories and print one markdown table: a row per "
        "combination of each sweep, labelled by the fields it held fixed (--fix) or by its directory.",
        epilog="example: swarmsplit table studies/factors/*",
    )
    p.add_argument("dirs", nargs="+", metavar="DIR", help="sweep directories (made by swarmsplit sweep)")
    p.set_defaults(func=cmd_table)
    _add_optimize_parser(sub)

    p = sub.add_parser(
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
    p.add_argument("--preset", default="calibrated")
    g = p.add_argument_group("study throughput (--study: instead of the rest)")
    g.add_argument("--study", action="store_true", help="runs of the paper's scenario a sweep gets through a minute")
    g.add_argument("--study-robots", default="10,50", metavar="N,N", help="robot counts (default: 10,50)")
    g.add_argument(
        "--study-runs", default="", metavar="N=K,...", help="runs K of the shorter sweep (default: 10=16,50=4)"
    )
    g.add_argument("--baseline", metavar="COMMIT", help="measure that commit's code beside this code's, alternating")
    g.add_argument("--jobs", type=int, default=default_jobs(), help="runs in parallel (default: cores)")
    g = p.add_argument_group("a long run's memory (--soak: instead of the rest)")
    g.add_argument(
        "--soak", action="store_true", help="a long realtime run, each process's RSS and private memory sampled"
    )
    g.add_argument("--soak-robots", type=int, default=50, metavar="N", help="robot processes (default: 50)")
    g.add_argument("--soak-minutes", type=float, default=10.0, metavar="M", help="wall minutes (default: 10)")
    g = p.add_argument_group("recording cost (--recording: instead of the rest)")
    g.add_argument("--recording", action="store_true", help="in-process runs with and without the recording")
    g.add_argument("--recording-robots", default="100", metavar="N,N", help="robot counts (default: 100)")
    g.add_argument("--recording-seconds", type=float, default=30.0, help="simulated seconds per run (default: 30)")
    g.add_argument("--robot-view", choices=("auto", "on", "off"), default="auto",
                   help="the robots' view in the recordings (default: auto, as `swarmsplit run`)")  # fmt: skip
    g.add_argument("--viewer", action="store_true", help="then time the web viewer opening the last recording")
    g.add_argument("--keep", type=Path, metavar="DIR", help="keep the runs (and recordings) in DIR")
    g.add_argument("--viewer-load", nargs="+", metavar="RRD",
                   help="instead: time the web viewer opening these recordings (load, then a click)")  # fmt: skip
    p.add_argument("--out", type=Path, default=Path("bench.json"), help="JSON results (default: bench.json)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_bench)

    p = sub.add_parser(
        "reproduce",
        help="run the paper's scenario and draw its Fig. 4-6",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Run the paper's scenario (10 robot processes, 120 s) and write PNG figures in the style of "
        "the paper's Fig. 4 (trajectories), Fig. 5 (headings) and Fig. 6 (angular velocities), plus a rerun "
        "blueprint with the same three panels.",
        epilog="outputs in --out: fig4_trajectories.png, fig5_headings.png, fig6_omega.png, reproduce.rbl, "
        "and everything `swarmsplit run` writes",
    )
    _add_run_args(p, out_default="runs/reproduce")
    p.set_defaults(out=Path("runs/reproduce"))
    p.add_argument("--transport", choices=("zenoh", "inproc"), default="zenoh", help="default: zenoh")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_reproduce)

    p = sub.add_parser(
        "view",
        help="open the rerun viewer on a run, or on several side by side",
        description="Open a run's recording in the rerun viewer; with several run directories, one recording of all "
        "of them replayed from their trajectories side by side on one timeline (the paper's three panels each).",
    )
    p.add_argument("dirs", nargs="+", metavar="DIR", help="a run directory (or an .rrd file); several: side by side")
    p.add_argument("--web", action="store_true", help="serve the web viewer on 127.0.0.1 instead of a native window")
    p.add_argument("--port", type=int, default=9090, help="web viewer port (default: 9090)")
    p.add_argument(
        "--screenshot",
        type=Path,
        metavar="PNG",
        help="serve the web viewer on loopback, screenshot it at the run's end with headless Chromium, and exit "
        '(needs chromium and pip install -e ".[view]")',
    )
    p.set_defaults(func=cmd_view)

    p = sub.add_parser(
        "agent",
        help="run robot process(es) that join a world",
        description="Run one robot (--id) or several (--ids 0-4) that connect to a world's endpoint.",
    )
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--id", type=int, help="robot id")
    g.add_argument("--ids", help="several robot ids, e.g. 0-4 or 0,2,5")
    p.add_argument("--run", required=True, help="run id the world printed")
    add_controller_args(p)
    p.add_argument("--mode", default="client", choices=("peer", "client", "router"))
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT", help="the world's endpoint")
    p.add_argument("--zenoh-config", default=None, metavar="FILE.json5")
    p.add_argument(
        "--credentials-dir",
        type=Path,
        metavar="DIR",
        help="directory with robot-<i>.json credentials files, as `swarmsplit world` printed",
    )
    add_tls_arg(p)
    p.add_argument("--world-timeout-s", type=float, default=2.5, metavar="S",
                   help="once ticks have come, exit when none has come for this long (default: 2.5; longer rides "
                   "out a longer network partition)")  # fmt: skip
    p.add_argument("--idle-timeout-s", type=float, default=60.0, metavar="S",
                   help="exit when nothing has arrived for this long (default: 60)")  # fmt: skip
    p.set_defaults(func=cmd_agent)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except ConfigError as exc:
        print(f"swarmsplit {args.command}: error: {one_line(str(exc))}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # Ctrl-C in a command that has nothing of its own to save (run and sweep do)
        print(f"swarmsplit {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())


__all__ = ["build_parser", "main"]
