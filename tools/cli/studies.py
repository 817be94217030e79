"""`swarmsplit sweep`, `ablate`, `optimize`, `table` and `results`: many runs, and their tables."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from swarmsplit.agents.process import add_controller_arg
from swarmsplit.runtime.processes import Exit
from swarmsplit.runtime.typed_toml import parse_sets
from swarmsplit.tools.cli.common import (
    add_fix,
    add_jobs,
    add_preset,
    add_quiet,
    add_scenario,
    add_seeds,
    add_transport,
    positive_ints,
)

DASK = "run the cells on an existing Dask distributed cluster, e.g. tcp://scheduler:8786 (workers need this package "
DASK += 'installed; pip install -e ".[dask]" here); default: local worker processes'


def add(sub: Any) -> None:
    p = sub.add_parser(
        "sweep",
        help="grid of runs over any field x seeds, in parallel, resumable",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Run every combination of the --set values for each seed. Finished runs are kept in "
        "OUT/cells and never rerun: run the same command again to resume (a run made from a preset or scenario "
        "file edited since runs again).",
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
        help="a field and its values: a scenario field, or a preset field with the prefix controller.; "
        "preset and scenario may be varied too (repeatable: the grid is their product)",
    )
    add_fix(p)
    add_seeds(p, 10)
    add_jobs(p)
    add_preset(p)
    add_scenario(p)
    add_transport(p, "inproc")
    p.add_argument("--record", action="store_true", help="keep a rerun recording and trajectory of every run")
    p.add_argument("--dask", metavar="ADDRESS", help=DASK)
    add_controller_arg(p)
    add_quiet(p)
    p.set_defaults(func=cmd_sweep)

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
    add_preset(p, help="the preset whose fields are reverted (default: calibrated)")
    p.add_argument("--against", default="paper", help="the preset they are reverted to (default: paper)")
    add_scenario(p)
    add_fix(p)
    add_seeds(p, 50)
    add_jobs(p)
    p.add_argument("--dask", metavar="ADDRESS", help=DASK)
    add_quiet(p)
    p.set_defaults(func=cmd_ablate)

    p = sub.add_parser(
        "optimize",
        help="search preset fields for the highest split rate (Optuna), resumable",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Search the given fields for the highest split rate: each trial runs the seeds of the search "
        "set under every condition and is scored by the 95 % Wilson lower bound of its split rate; with --stages a "
        "trial that cannot beat the best after a stage is pruned; the best trial is then run on held-out seeds. "
        "The study is kept in OUT/study.db and OUT/trials.csv: the same command again resumes it.",
        epilog="examples:\n"
        "  swarmsplit optimize --out studies/opt --preset announced --scenario real_board --seeds 20 --trials 40 \\\n"
        "      --param controller.weights.alpha=float:1:12 --param controller.perception.track_headings=bool \\\n"
        "      --param controller.pairing.relative_window_ticks=int:2:8 \\\n"
        "      --param controller.pairing.c_star=float:0.3:3:log\n"
        "  swarmsplit optimize --out studies/opt2 --params space.toml --trials 60 --stages 10,30\n"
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
    add_preset(p, help="the preset the trials change (default: calibrated)")
    add_scenario(p)
    add_fix(p)
    p.add_argument(
        "--condition",
        action="append",
        default=[],
        metavar="NAME:[scenario=S,]KEY=VALUE,...",
        help="run every trial under this condition too (repeatable): the score pools the splits of all, "
        "the report gives each",
    )
    p.add_argument("--seeds", type=int, default=20, help="seeds a trial runs (default: 20)")
    p.add_argument("--seed-start", type=int, default=0, help="first search seed (default: 0)")
    p.add_argument("--holdout", type=int, default=50, help="held-out seeds for the final report (default: 50)")
    p.add_argument("--holdout-start", type=int, default=1000, help="first held-out seed (default: 1000)")
    p.add_argument("--trials", type=int, default=40, help="trials in all, counting those already done (default: 40)")
    add_jobs(p)
    p.add_argument("--sampler", choices=("tpe", "cmaes"), default="tpe", help="Optuna's sampler (default: tpe)")
    p.add_argument(
        "--stages",
        metavar="N,N,...",
        help="seeds after which a trial that cannot beat the best is "
        "pruned, e.g. 10,30 (default: none, every trial runs every seed); a study may "
        "resume with other stages, recorded in its study.json",
    )
    add_controller_arg(p)
    add_quiet(p)
    p.set_defaults(func=cmd_optimize)

    p = sub.add_parser(
        "table",
        help="one markdown table of several sweeps",
        description="Read the finished runs of several sweep directories and print one markdown table: a row per "
        "combination of each sweep, labelled by the fields it held fixed (--fix) or by its directory.",
        epilog="example: swarmsplit table studies/factors/*",
    )
    p.add_argument("dirs", nargs="+", metavar="DIR", help="sweep directories (made by swarmsplit sweep)")
    p.set_defaults(func=cmd_table)

    p = sub.add_parser(
        "results",
        help="the headline studies (every preset, its flocking control, both scenarios, three stimulus times)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="The studies behind docs/results.md, listed in a plan (default studies/results/plan.toml): "
        "with --run, every study not finished runs (each a resumable sweep in OUT/<name>); then the table of "
        "split rates on the plan's held-out seeds, with 95 % Wilson intervals, is printed from the studies' "
        "aggregate.csv; --write also writes OUT/results.md and the rates a run quotes when it does not split.",
        epilog="examples:\n"
        "  swarmsplit results                                  the table from the committed studies\n"
        "  swarmsplit results --run --write --jobs 2           run what is missing, then write the table\n"
        "  swarmsplit results --run --only pairing-t40         one study of the plan\n"
        "  swarmsplit results --write --docs docs/results.md   the page's generated tables from the studies",
    )
    p.add_argument(
        "--plan",
        type=Path,
        default=Path("studies/results/plan.toml"),
        metavar="FILE.toml",
        help="the studies to run and tabulate (default: studies/results/plan.toml)",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=Path("studies/results"),
        metavar="DIR",
        help="where the studies are (default: studies/results)",
    )
    p.add_argument("--run", action="store_true", help="run every study of the plan that has not finished")
    p.add_argument("--only", action="append", default=[], metavar="NAME", help="only this study (repeatable)")
    p.add_argument(
        "--preset",
        action="append",
        default=[],
        dest="presets",
        metavar="NAME",
        help="with --run: only this preset of each study (repeatable); the rest keep their finished runs",
    )
    p.add_argument(
        "--write",
        action="store_true",
        help="write OUT/results.md and tools/experiment/rates.json (the rates `swarmsplit run` quotes)",
    )
    p.add_argument(
        "--docs",
        action="append",
        default=[],
        metavar="PAGE.md",
        help="replace each generated block of this page (between '<!-- swarmsplit results: NAME -->' and "
        "'<!-- /swarmsplit results -->'; NAME: table, failures, criterion, claims, 'search DIRNAME' or "
        "'ablation DIRNAME', the plan's) by the table it names, from the committed studies (repeatable)",
    )
    add_jobs(p)
    add_quiet(p)
    p.set_defaults(func=cmd_results)


def cmd_sweep(args: argparse.Namespace) -> int:
    from swarmsplit.tools import api  # the API loads the world; `swarmsplit agent` must not
    from swarmsplit.tools.studies.sweep import SweepRequest, cells_of, parse_grid

    grid = parse_grid(args.set)  # no --set: one combination (the --fix values), many seeds
    kw = {
        "out": args.out,
        "grid": grid,
        "seeds": args.seeds,
        "seed_start": args.seed_start,
        "jobs": args.jobs,
        "preset": args.preset,
        "scenario": args.scenario,
        "fix": parse_sets(args.fix),
        "transport": args.transport,
        "record": args.record,
        "controller": args.controller,
        "dask": args.dask,
        "progress": not args.quiet,
    }
    n = len(cells_of(SweepRequest(out=args.out, grid=grid, seeds=args.seeds)))
    if args.check:
        api.sweep(**kw, check=True)
        print(f"swarmsplit sweep: check passed: {n} runs; nothing started")
        return Exit.OK
    where = f"the Dask cluster at {args.dask}" if args.dask else f"{args.jobs} jobs"
    print(
        f"swarmsplit sweep: {n} runs ({n // max(1, args.seeds)} combinations x {args.seeds} seeds), {where}, "
        f"transport {args.transport} -> {args.out}",
        file=sys.stderr,
    )
    try:
        result = api.sweep(**kw)
    except KeyboardInterrupt:
        print("swarmsplit sweep: interrupted; finished runs are kept, rerun the command to resume", file=sys.stderr)
        return Exit.INTERRUPTED
    assert result is not None
    print((args.out / "aggregate.md").read_text().rstrip("\n") if len(result.rates) else "no finished runs")
    print(
        f"results: {args.out}/results.csv, {args.out}/aggregate.csv, {args.out}/aggregate.md"
        + (f", {args.out}/*.png" if 1 <= len(grid) <= 2 else "")
    )
    if result.failed:
        print(f"swarmsplit sweep: {result.failed} runs failed; rerun the same command to retry them", file=sys.stderr)
        return Exit.FAILED
    return Exit.OK


def cmd_ablate(args: argparse.Namespace) -> int:
    from swarmsplit.tools import api  # the API loads the world; `swarmsplit agent` must not

    kw = {
        "out": args.out,
        "preset": args.preset,
        "against": args.against,
        "scenario": args.scenario,
        "fix": parse_sets(args.fix),
        "seeds": args.seeds,
        "seed_start": args.seed_start,
        "jobs": args.jobs,
        "dask": args.dask,
        "progress": not args.quiet,
    }
    if args.check:
        api.ablate(**kw, check=True)
        print(f"swarmsplit ablate: check passed: {args.preset} against {args.against}, {args.seeds} seeds; nothing run")
        return Exit.OK
    try:
        result = api.ablate(**kw)
    except KeyboardInterrupt:
        print("swarmsplit ablate: interrupted; finished runs are kept, rerun the command to resume", file=sys.stderr)
        return Exit.INTERRUPTED
    assert result is not None
    print((args.out / "ablation.md").read_text())
    print(
        f"results: {args.out}/ablation.md, {args.out}/ablation.csv, {args.out}/variants/ ({len(result.table)} variants)"
    )
    return Exit.OK


def cmd_optimize(args: argparse.Namespace) -> int:
    from swarmsplit.tools import api  # the API loads the world; `swarmsplit agent` must not

    kw = {
        "out": args.out,
        "params": args.param,
        "params_file": args.params,
        "preset": args.preset,
        "scenario": args.scenario,
        "fix": parse_sets(args.fix),
        "conditions": args.condition,
        "seeds": args.seeds,
        "seed_start": args.seed_start,
        "holdout": args.holdout,
        "holdout_start": args.holdout_start,
        "trials": args.trials,
        "jobs": args.jobs,
        "sampler": args.sampler,
        "controller": args.controller,
        "stages": positive_ints(args.stages, "--stages") if args.stages else [],
        "progress": not args.quiet,
    }
    if args.check:
        api.optimize(**kw, check=True)
        print(
            f"swarmsplit optimize: check passed: {len(args.param)} fields on the command line"
            + (f" and {args.params}" if args.params else "")
            + "; nothing run"
        )
        return Exit.OK
    conds = f" under {len(args.condition)} conditions" if args.condition else ""
    print(
        f"swarmsplit optimize: {args.trials} trials x {args.seeds} seeds{conds}, then the best on {args.holdout} "
        f"held-out seeds; {args.jobs} jobs -> {args.out}",
        file=sys.stderr,
    )
    try:
        study = api.optimize(**kw)
    except KeyboardInterrupt:
        print("swarmsplit optimize: interrupted; rerun the same command to resume the study", file=sys.stderr)
        return Exit.INTERRUPTED
    assert study is not None
    print((args.out / "report.md").read_text())
    hb = study.report["holdout_best"]
    print(f"best on held-out seeds: {hb['splits']}/{hb['runs']}; preset: {study.best_preset}")
    return Exit.OK


def cmd_table(args: argparse.Namespace) -> int:
    from swarmsplit.tools import api  # the API loads the world; `swarmsplit agent` must not

    print(api.table(args.dirs))
    return Exit.OK


def cmd_results(args: argparse.Namespace) -> int:
    from swarmsplit.tools import api  # the API loads the world; `swarmsplit agent` must not

    kw = {
        "plan": args.plan,
        "out": args.out,
        "only": args.only,
        "presets": args.presets,
        "jobs": args.jobs,
        "docs": args.docs,
    }
    if args.check:
        api.results(**kw, check=True)
        print(f"swarmsplit results: check passed: {args.plan}" + "".join(f", {d}" for d in args.docs) + "; nothing run")
        return Exit.OK
    try:
        res = api.results(**kw, run=args.run, write=args.write, progress=not args.quiet)
    except KeyboardInterrupt:
        print("swarmsplit results: interrupted; finished runs are kept, rerun the command to resume", file=sys.stderr)
        return Exit.INTERRUPTED
    assert res is not None
    print(res.table)
    if res.written:
        print("written: " + ", ".join(str(p) for p in res.written))
    return Exit.OK
