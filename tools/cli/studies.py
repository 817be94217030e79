"""`swarmsplit sweep`, `ablate`, `optimize`, `table` and `results`: many runs, and their tables."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from swarmsplit.runtime.options import add_flags, from_args, make
from swarmsplit.runtime.processes import Exit, default_jobs
from swarmsplit.tools.cli.common import subcommand
from swarmsplit.tools.options import (
    CLI_DEFAULTS,
    AblateOptions,
    OptimizeOptions,
    ResultsOptions,
    SweepOptions,
    with_experiment,
)


def add(sub: Any) -> None:
    p = subcommand(
        sub,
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
    add_flags(p, SweepOptions, defaults=CLI_DEFAULTS, helps={"out": "sweep directory (resumable)"})
    p.set_defaults(func=cmd_sweep, parser=p)

    p = subcommand(
        sub,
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
    add_flags(p, AblateOptions, defaults=CLI_DEFAULTS, helps={"out": "ablation directory (resumable)"})
    p.set_defaults(func=cmd_ablate)

    p = subcommand(
        sub,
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
        "outputs: report.md, report.json, best.toml (a preset), history.png, importance.png, trials.csv, study.db "
        '(browse it: optuna-dashboard sqlite:///OUT/study.db, pip install -e ".[dashboard]"), cells/ (every run\'s '
        "summary)\n"
        'needs Optuna: pip install -e ".[optimize]"',
    )
    add_flags(p, OptimizeOptions, defaults=CLI_DEFAULTS, helps={"out": "study directory (resumable)"})
    p.set_defaults(func=cmd_optimize)

    p = subcommand(
        sub,
        "table",
        help="one markdown table of several sweeps",
        description="Read the finished runs of several sweep directories and print one markdown table: a row per "
        "combination of each sweep, labelled by the fields it held fixed (--fix) or by its directory.",
        epilog="example: swarmsplit table studies/factors/*",
    )
    p.add_argument("dirs", nargs="+", metavar="DIR", help="sweep directories (made by swarmsplit sweep)")
    p.set_defaults(func=cmd_table)

    p = subcommand(
        sub,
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
    add_flags(p, ResultsOptions, defaults=CLI_DEFAULTS)
    p.set_defaults(func=cmd_results)


def cmd_sweep(args: argparse.Namespace) -> int:
    from swarmsplit.tools import api  # the API loads the world; `swarmsplit agent` must not
    from swarmsplit.tools.studies.sweep import SweepRequest, cells_of

    kw = from_args(SweepOptions, args, given=args.parser, always=("progress",))
    o = make(SweepOptions, with_experiment(SweepOptions, kw, "sweep"), where="sweep")
    grid, conds = dict(o.grid or {}), dict(o.conditions or {})
    n = len(cells_of(SweepRequest(out=o.out, grid=grid, seeds=o.seeds, conditions=conds)))
    api.sweep(**kw, check=True)  # every cell's fields refused before the line that says what will run
    if args.check:
        print(f"swarmsplit sweep: check passed: {n} runs; nothing started")
        return Exit.OK
    where = f"the Dask cluster at {o.dask}" if o.dask else f"{o.jobs or default_jobs()} jobs"
    print(
        f"swarmsplit sweep: {n} runs ({n // max(1, o.seeds)} combinations x {o.seeds} seeds), {where}, "
        f"transport {o.transport} -> {o.out}",
        file=sys.stderr,
    )
    try:
        result = api.sweep(**kw)
    except KeyboardInterrupt:
        print("swarmsplit sweep: interrupted; finished runs are kept, rerun the command to resume", file=sys.stderr)
        return Exit.INTERRUPTED
    assert result is not None
    print((o.out / "aggregate.md").read_text().rstrip("\n") if len(result.rates) else "no finished runs")
    print(
        f"results: {o.out}/results.csv, {o.out}/aggregate.csv, {o.out}/aggregate.md"
        + (f", {o.out}/*.png" if 1 <= len(o.grid or {}) <= 2 else "")
    )
    if result.failed:
        print(f"swarmsplit sweep: {result.failed} runs failed; rerun the same command to retry them", file=sys.stderr)
        return Exit.FAILED
    return Exit.OK


def cmd_ablate(args: argparse.Namespace) -> int:
    from swarmsplit.tools import api  # the API loads the world; `swarmsplit agent` must not

    kw = from_args(AblateOptions, args)
    if args.check:
        api.ablate(**kw, check=True)
        print(
            f"swarmsplit ablate: check passed: {kw['preset']} against {kw['against']}, {kw['seeds']} seeds; nothing run"
        )
        return Exit.OK
    try:
        result = api.ablate(**kw)
    except KeyboardInterrupt:
        print("swarmsplit ablate: interrupted; finished runs are kept, rerun the command to resume", file=sys.stderr)
        return Exit.INTERRUPTED
    assert result is not None
    out = kw["out"]
    print((out / "ablation.md").read_text())
    print(f"results: {out}/ablation.md, {out}/ablation.csv, {out}/variants/ ({len(result.table)} variants)")
    return Exit.OK


def cmd_optimize(args: argparse.Namespace) -> int:
    from swarmsplit.tools import api  # the API loads the world; `swarmsplit agent` must not

    kw = from_args(OptimizeOptions, args)
    o = OptimizeOptions(**kw)
    api.optimize(**kw, check=True)  # every field refused before the line that says what will run
    if args.check:
        print(
            f"swarmsplit optimize: check passed: {len(o.params)} fields on the command line"
            + (f" and {o.params_file}" if o.params_file else "")
            + "; nothing run"
        )
        return Exit.OK
    conds = f" under {len(o.conditions)} conditions" if o.conditions else ""
    print(
        f"swarmsplit optimize: {o.trials} trials x {o.seeds} seeds{conds}, then the best on {o.holdout} "
        f"held-out seeds; {o.jobs or default_jobs()} jobs -> {o.out}",
        file=sys.stderr,
    )
    try:
        study = api.optimize(**kw)
    except BaseException as exc:
        if not _from_interrupt(exc):
            raise
        print("swarmsplit optimize: interrupted; rerun the same command to resume the study", file=sys.stderr)
        return Exit.INTERRUPTED
    assert study is not None
    print((o.out / "report.md").read_text())
    hb = study.report["holdout_best"]
    print(f"best on held-out seeds: {hb['splits']}/{hb['runs']}; preset: {study.best_preset}")
    return Exit.OK


def _from_interrupt(exc: BaseException | None) -> bool:
    """Whether `exc` is Ctrl-C or SIGTERM, or an error raised while one unwound: an interrupt that lands inside
    optuna's write of a trial can end as the database's error, the interrupt as its context. A study's database
    commits each trial whole, so a resumed study starts from the last trial committed."""
    seen = 0
    while exc is not None and seen < 20:
        if isinstance(exc, KeyboardInterrupt):
            return True
        exc, seen = exc.__cause__ or exc.__context__, seen + 1
    return False


def cmd_table(args: argparse.Namespace) -> int:
    from swarmsplit.tools import api  # the API loads the world; `swarmsplit agent` must not

    print(api.table(args.dirs))
    return Exit.OK


def cmd_results(args: argparse.Namespace) -> int:
    from swarmsplit.tools import api  # the API loads the world; `swarmsplit agent` must not

    kw = from_args(ResultsOptions, args)
    if args.check:
        api.results(**kw, check=True)
        print(f"swarmsplit results: check passed: {args.plan}" + "".join(f", {d}" for d in args.docs) + "; nothing run")
        return Exit.OK
    try:
        res = api.results(**kw)
    except KeyboardInterrupt:
        print("swarmsplit results: interrupted; finished runs are kept, rerun the command to resume", file=sys.stderr)
        return Exit.INTERRUPTED
    assert res is not None
    print(res.table)
    if res.written:
        print("written: " + ", ".join(str(p) for p in res.written))
    return Exit.OK
