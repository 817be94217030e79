"""The Python API: everything the command line does, by keyword, returning records and tables (docs/api.md).

    import swarmsplit
    run = swarmsplit.run(preset="robust", scenario="real_board", seed=3, transport="inproc")
    run.summary.split, run.summary.outcome, run.trajectory["pose"].shape
    rates = swarmsplit.sweep(out="studies/loss", grid={"channel.loss": [0.0, 0.3]}, seeds=20).rates

The command line (tools/cli/) is a thin layer over these functions: it parses, calls one of them and prints.
Options are the command's, spelled as Python keywords (`latency_ms` for --latency-ms); `set` takes what
`--set` takes, `{"channel.loss": 0.3, "controller.pairing.c_star": 2}`. Every bad input raises
`ConfigError` (a ValueError) whose message names the option, field or file.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from swarmsplit.agents.config import DEFAULT_PRESET, split_sets
from swarmsplit.agents.interface import BUILTIN, DEFAULT_CONTROLLER
from swarmsplit.runtime.processes import default_jobs
from swarmsplit.runtime.typed_toml import ConfigError, output_dir
from swarmsplit.world.summary import RunSummary, read_summary

if TYPE_CHECKING:
    import numpy as np
    import pandas as pd

    from swarmsplit.world.scenario import Scenario

DEFAULT_RUNS = Path("runs")


# --------------------------------------------------------------------------- one run


@dataclasses.dataclass(frozen=True)
class Run:
    """A finished (or interrupted) run: its summary, where its files are, and its trajectory when asked for."""

    out: Path
    summary: RunSummary
    exit_code: int = 0
    message: str = ""
    warnings: tuple[str, ...] = ()  # what was said before it ran (a replay on another machine, ...)

    @functools.cached_property
    def trajectory(self) -> dict[str, np.ndarray]:
        """trajectory.npz's arrays: t (T+1), pose (T+1, N, 3), omega (T, N), labels (T+1, N), partner (T, N)."""
        import numpy as np

        path = self.out / "trajectory.npz"
        if not path.exists():
            raise ConfigError(f"{path}: no trajectory (a sweep keeps only the summary of each run)")
        with np.load(path) as data:
            return {k: data[k] for k in data.files}

    @property
    def recording(self) -> Path | None:
        """run.rrd, when the run was recorded."""
        rrd = self.out / "run.rrd"
        return rrd if rrd.exists() else None

    @property
    def split(self) -> bool:
        return self.summary.split


def scenario_of(
    scenario: str | Path | None = None,
    *,
    robots: int | None = None,
    seed: int | None = None,
    duration: float | None = None,
    loss: float | None = None,
    latency_ms: float | None = None,
    jitter_ms: float | None = None,
    set: Mapping[str, Any] | None = None,
) -> Scenario:
    """The scenario a run would use: a name or file, its fields set by the flags' keywords and by `set` (the
    keys without the controller. prefix)."""
    from swarmsplit.world.scenario import load_scenario

    overrides = split_sets(set or {})[0]
    flags = {
        "run.robots": robots,
        "run.seed": seed,
        "run.duration_s": duration,
        "channel.loss": loss,
        "channel.latency_ms": latency_ms,
        "channel.jitter_ms": jitter_ms,
    }
    for key, value in flags.items():
        if value is not None:
            overrides[key] = value
    return load_scenario(scenario, overrides)


def controller_overrides(set: Mapping[str, Any] | None) -> dict[str, Any]:
    """The preset fields of a `set` (its controller. keys, without the prefix)."""
    return split_sets(set or {})[1]


def replay_of(summary_path: str | Path, out: Path | None) -> tuple[Path, str, str, str, list[str]]:
    """For `run(from_summary=...)`: the run's own scenario and preset written as files in its new directory
    (`out`, or next to the old one with -again), its controller, and what may make the replay differ."""
    from swarmsplit.tools.experiment.provenance import commit, numerics, replay_files

    made_in = Path(summary_path).resolve().parent
    out = out or (made_in.with_name(made_in.name + "-again") if made_in.name else Path("again"))
    scenario, preset, summary = replay_files(Path(summary_path), out)
    made = summary.get("provenance") or {}
    warnings = []
    if made.get("commit") and made["commit"] != commit()["commit"]:
        warnings.append(f"that run was made at commit {made['commit'][:12]}, this code is another: the run may differ")
    if made.get("numerics") and made["numerics"] != numerics():
        warnings.append(
            f"that run was made on {made['numerics']}, this machine is {numerics()}: the run may differ "
            "in the last bits and so in its outcome"
        )
    if summary.get("mode") == "realtime":
        warnings.append("that run ticked in real time, which no run repeats exactly")
    return out, str(scenario), str(preset), summary.get("controller", DEFAULT_CONTROLLER), warnings


def default_out(seed: int) -> Path:
    """Where a run writes unless told: runs/<time>-seed<S>."""
    return DEFAULT_RUNS / f"{time.strftime('%Y%m%d-%H%M%S')}-seed{seed}"


RUN_DEFAULTS: dict[str, Any] = dict(
    scenario=None,
    preset=DEFAULT_PRESET,
    controller=DEFAULT_CONTROLLER,
    robots=None,
    seed=None,
    duration=None,
    loss=None,
    latency_ms=None,
    jitter_ms=None,
    set=None,
    out=None,
    record=True,
    robot_view="auto",
    transport="zenoh",
    mode="lockstep",
    tls=None,
    insecure=False,
    progress=False,
    spawn_agents=True,
    listen=None,
    connect=None,
    run_id=None,
    zenoh_config=None,
    credentials_dir=None,
    from_summary=None,
    dask=None,
)


@dataclasses.dataclass(frozen=True)
class RunPlan:
    """What `run(**keywords)` will do, found before anything starts: the scenario, where it writes, what a
    replay (`from_summary`) warns of, and the keywords with the replay's files in (`run(**plan.keywords)`)."""

    scenario: Scenario
    out: Path
    keywords: dict[str, Any]
    warnings: tuple[str, ...] = ()


def plan_run(**keywords: Any) -> RunPlan:
    """The plan of a run with `run`'s keywords; ConfigError for an unknown keyword or bad input."""
    unknown = set(keywords) - set(RUN_DEFAULTS)
    if unknown:
        raise ConfigError(f"run: unknown keywords {sorted(unknown)}")
    kw = RUN_DEFAULTS | keywords
    warnings: list[str] = []
    if kw["from_summary"] is not None:
        fields = ("robots", "seed", "duration", "loss", "latency_ms", "jitter_ms")
        if kw["scenario"] or kw["preset"] != DEFAULT_PRESET or kw["set"] or any(kw[f] is not None for f in fields):
            raise ConfigError(
                "--from runs a run again as it was: it takes no --scenario, --preset, --set or field flags"
            )
        out, kw["scenario"], kw["preset"], kw["controller"], warnings = replay_of(
            kw["from_summary"], Path(kw["out"]) if kw["out"] else None
        )
        kw["out"], kw["from_summary"] = out, None
    sc = scenario_of(
        kw["scenario"],
        robots=kw["robots"],
        seed=kw["seed"],
        duration=kw["duration"],
        loss=kw["loss"],
        latency_ms=kw["latency_ms"],
        jitter_ms=kw["jitter_ms"],
        set=kw["set"],
    )
    kw["out"] = Path(kw["out"]) if kw["out"] is not None else default_out(sc.run.seed)
    return RunPlan(sc, kw["out"], kw, tuple(warnings))


def run(
    *,
    scenario: str | Path | None = None,
    preset: str = DEFAULT_PRESET,
    controller: str = DEFAULT_CONTROLLER,
    robots: int | None = None,
    seed: int | None = None,
    duration: float | None = None,
    loss: float | None = None,
    latency_ms: float | None = None,
    jitter_ms: float | None = None,
    set: Mapping[str, Any] | None = None,
    out: str | Path | None = None,
    record: bool = True,
    robot_view: str = "auto",
    transport: str = "zenoh",
    mode: str = "lockstep",
    tls: str | Path | None = None,
    insecure: bool = False,
    progress: bool = False,
    spawn_agents: bool = True,
    listen: str | None = None,
    connect: str | None = None,
    run_id: str | None = None,
    zenoh_config: str | None = None,
    credentials_dir: str | Path | None = None,
    from_summary: str | Path | None = None,
    dask: str | None = None,
) -> Run:
    """Stage one run (`swarmsplit run`; with spawn_agents=False, `swarmsplit world`): the world here, the robots
    as OS processes on a zenoh bus (transport="zenoh") or in this process ("inproc"). Returns the finished run,
    whose summary.json, trajectory.npz and run.rrd are in `out`. A run that fails or is interrupted returns too,
    with its exit code and the reason; bad input raises ConfigError. `from_summary`: run a summary.json's run
    again as it was (its scenario and preset), in `out` or beside it. `dask`: the robot processes on the
    workers of the Dask cluster at that address (tools/experiment/placement.py)."""
    from swarmsplit.tools.experiment.launch import RunRequest
    from swarmsplit.tools.experiment.launch import run as launch

    plan = plan_run(**{k: v for k, v in locals().items() if k in RUN_DEFAULTS})
    kw = plan.keywords
    result = launch(
        RunRequest(
            scenario=plan.scenario,
            preset=kw["preset"],
            out=plan.out,
            record=kw["record"],
            transport=kw["transport"],
            progress=kw["progress"],
            controller=kw["controller"],
            controller_overrides=controller_overrides(kw["set"]),
            spawn_agents=kw["spawn_agents"],
            secure=not kw["insecure"],
            mode=kw["mode"],
            credentials_dir=Path(kw["credentials_dir"]) if kw["credentials_dir"] else None,
            listen=kw["listen"],
            connect=kw["connect"],
            run_id=kw["run_id"],
            zenoh_config=kw["zenoh_config"],
            tls_dir=Path(kw["tls"]) if kw["tls"] else None,
            robot_view=kw["robot_view"],
            dask=kw["dask"],
        )
    )
    return Run(plan.out, result.summary, int(result.exit_code), result.message, plan.warnings)


def check_run(
    *,
    scenario: str | Path | None = None,
    preset: str = DEFAULT_PRESET,
    controller: str = DEFAULT_CONTROLLER,
    robots: int | None = None,
    seed: int | None = None,
    duration: float | None = None,
    loss: float | None = None,
    latency_ms: float | None = None,
    jitter_ms: float | None = None,
    set: Mapping[str, Any] | None = None,
    out: str | Path | None = None,
    transport: str = "zenoh",
    tls: str | Path | None = None,
    listen: str | None = None,
    connect: str | None = None,
    zenoh_config: str | None = None,
    dask: str | None = None,
    **_ignored: Any,
) -> Scenario:
    """What `run(...)` would check before it starts anything (`swarmsplit --check run`): the preset builds a
    controller, the robots can be placed, the output directory can be made, the bus configuration loads.
    Returns the scenario; ConfigError naming what is wrong."""
    from swarmsplit.agents.interface import controller_factory
    from swarmsplit.world.sim import World

    sc = scenario_of(
        scenario,
        robots=robots,
        seed=seed,
        duration=duration,
        loss=loss,
        latency_ms=latency_ms,
        jitter_ms=jitter_ms,
        set=set,
    )
    controller_factory(controller, preset, controller_overrides(set))(0)
    World(sc)  # the initial placement (init.square_m) and every model's tables
    output_dir(out or DEFAULT_RUNS, create=False)
    if transport == "zenoh":
        from swarmsplit.runtime.zenoh_session import make_config

        make_config(
            mode="client" if connect else "router",
            connect=[connect] if connect else [],
            listen=[listen] if listen and not connect else [],
            config_file=zenoh_config,
            tls_dir=tls,
        )
    elif transport != "inproc":
        raise ConfigError(f"--transport: {transport!r} is not one of zenoh, inproc")
    if dask is not None:
        if transport != "zenoh":
            raise ConfigError("--dask places the robot processes on a cluster: it needs --transport zenoh")
        from swarmsplit.tools.experiment.placement import DaskRobots

        DaskRobots(dask).client.close()  # the scheduler answers and has workers
    return sc


@dataclasses.dataclass(frozen=True)
class Reproduction:
    """The paper's experiment reproduced: a batch of seeds run in process, its split rate with its 95 % Wilson
    interval, and the first seed that split (or the first seed, if none did) run again for review: recorded,
    with the paper's Fig. 4-6 drawn from it."""

    out: Path
    splits: int
    runs: int
    interval: tuple[float, float]
    seeds: tuple[int, int]  # the batch's first and last seed
    shown_seed: int  # the seed run again: the first that split, or the first seed when none did
    run: Run
    figures: tuple[Path, ...]

    @property
    def rate(self) -> float:
        return self.splits / self.runs if self.runs else 0.0


def reproduce(
    *,
    out: str | Path = "runs/reproduce",
    seeds: int = 20,
    seed_start: int = 0,
    scenario: str | Path | None = None,
    preset: str = DEFAULT_PRESET,
    controller: str = DEFAULT_CONTROLLER,
    robots: int | None = None,
    duration: float | None = None,
    loss: float | None = None,
    latency_ms: float | None = None,
    jitter_ms: float | None = None,
    set: Mapping[str, Any] | None = None,
    transport: str = "zenoh",
    robot_view: str = "auto",
    jobs: int | None = None,
    progress: bool = False,
) -> Reproduction:
    """`swarmsplit reproduce`: `seeds` runs of the scenario in process (a sweep in OUT/batch), their split rate,
    then the first that split run again with `transport` (robot processes by default) and recorded in
    OUT/run, with Fig. 4-6 and a rerun blueprint of the paper's panels."""
    from swarmsplit.tools.review.figures import make_figures
    from swarmsplit.tools.studies.sweep import wilson
    from swarmsplit.world.recording import save_paper_blueprint

    out = Path(out)
    fields = {
        k: v
        for k, v in {
            "run.robots": robots,
            "run.duration_s": duration,
            "channel.loss": loss,
            "channel.latency_ms": latency_ms,
            "channel.jitter_ms": jitter_ms,
        }.items()
        if v is not None
    }
    fix = {**fields, **dict(set or {})}
    batch = sweep(
        out=out / "batch",
        seeds=seeds,
        seed_start=seed_start,
        preset=preset,
        scenario=scenario,
        fix=fix,
        controller=controller,
        jobs=jobs,
        progress=progress,
    )
    assert batch is not None
    runs = batch.runs.sort_values("seed")
    k, n = int(runs["split"].sum()), len(runs)
    split_seeds = runs.loc[runs["split"].astype(bool), "seed"].tolist()
    shown = int(split_seeds[0]) if split_seeds else seed_start
    again = run(
        scenario=scenario,
        preset=preset,
        controller=controller,
        seed=shown,
        robots=robots,
        duration=duration,
        loss=loss,
        latency_ms=latency_ms,
        jitter_ms=jitter_ms,
        set=set,
        out=out / "run",
        record=True,
        robot_view=robot_view,
        transport=transport,
        progress=progress,
    )
    figures: tuple[Path, ...] = ()
    if again.exit_code == 0:
        figures = tuple(make_figures(again.out))
        save_paper_blueprint(again.out / "reproduce.rbl")
    return Reproduction(out, k, n, wilson(k, n), (seed_start, seed_start + seeds - 1), shown, again, figures)


def measured_rate(preset: str, scenario: str | None) -> dict[str, Any] | None:
    """The split rate measured for a named preset on a named scenario, with its interval and the seeds it was
    measured on (docs/results.md, from tools/experiment/rates.json), or None when there is none."""
    from swarmsplit.tools.experiment.rates import rate_of

    return rate_of(preset, scenario or "paper")


# --------------------------------------------------------------------------- many runs


@dataclasses.dataclass(frozen=True)
class Sweep:
    """A sweep's tables: `runs` one row per run (every varied field, the seed, every scalar of its summary),
    `rates` one row per combination (its split rate and 95 % Wilson interval, its failures by outcome)."""

    out: Path
    runs: pd.DataFrame
    rates: pd.DataFrame
    failed: int = 0


def _frame(rows: Sequence[Mapping[str, Any]]) -> pd.DataFrame:
    import pandas as pd

    return pd.DataFrame(list(rows))


def sweep(
    *,
    out: str | Path,
    grid: Mapping[str, Sequence[Any]] | None = None,
    seeds: int = 10,
    seed_start: int = 0,
    jobs: int | None = None,
    preset: str = DEFAULT_PRESET,
    scenario: str | Path | None = None,
    fix: Mapping[str, Any] | None = None,
    transport: str = "inproc",
    record: bool = False,
    controller: str = DEFAULT_CONTROLLER,
    dask: str | None = None,
    progress: bool = False,
    check: bool = False,
) -> Sweep | None:
    """Every combination of the `grid`'s values (field -> values; `preset` and `scenario` may be keys) times
    `seeds` seeds (`swarmsplit sweep`), in parallel, resumable: finished runs in OUT/cells are never run again.
    With check=True only validates (returns None)."""
    from swarmsplit.tools.studies.sweep import SweepRequest, validate
    from swarmsplit.tools.studies.sweep import sweep as run_sweep

    req = SweepRequest(
        out=Path(out),
        grid={k: list(v) for k, v in (grid or {}).items()},
        seeds=seeds,
        seed_start=seed_start,
        jobs=jobs or default_jobs(),
        preset=preset,
        scenario=str(scenario) if scenario else None,
        fixed=dict(fix or {}),
        transport=transport,
        record=record,
        progress=progress,
        controller=controller,
        dask=dask,
    )
    _check_counts(seeds=seeds, jobs=req.jobs, seed_start=seed_start)
    if check:
        validate(req)
        return None
    rows, agg, failed = run_sweep(req)
    return Sweep(req.out, _frame(rows), _frame(agg), failed)


MAX_SEEDS = 100_000  # seeds (or trials) of one sweep or study: its cells are listed up front


def _check_counts(*, seeds: int, jobs: int, seed_start: int) -> None:
    if not (1 <= seeds <= MAX_SEEDS and 1 <= jobs <= 4096 and 0 <= seed_start <= 0xFFFFFFFF):
        raise ConfigError(f"--seeds takes 1 to {MAX_SEEDS}, --jobs 1 to 4096, --seed-start 0 to 2^32 - 1")


def table(dirs: Sequence[str | Path]) -> str:
    """One markdown table of several sweeps (`swarmsplit table`): a row per combination of each."""
    from swarmsplit.tools.studies.sweep import combined_table

    return combined_table([Path(d) for d in dirs])


@dataclasses.dataclass(frozen=True)
class Results:
    """The headline table (markdown) of a results plan's studies, and the files written (`swarmsplit results`)."""

    table: str
    cells: pd.DataFrame  # one row per (controller, preset, scenario, column): splits, runs, interval, failures
    written: tuple[Path, ...] = ()


def results(
    *,
    plan: str | Path = "studies/results/plan.toml",
    out: str | Path = "studies/results",
    only: Sequence[str] = (),
    presets: Sequence[str] = (),
    jobs: int | None = None,
    run: bool = False,
    write: bool = False,
    docs: Sequence[str | Path] = (),
    progress: bool = False,
    check: bool = False,
) -> Results | None:
    """The headline studies (`swarmsplit results`): with run=True every study of the plan not finished runs
    (resumable sweeps in OUT/<name>); the table is read from their aggregate.csv; write=True writes
    OUT/results.md and the rates `swarmsplit run` quotes; each page of `docs` has its generated blocks
    (`<!-- swarmsplit results: NAME -->`) replaced by the tables they name, and is listed in `written` when one
    changed. With check=True only validates (returns None)."""
    import pandas as pd

    from swarmsplit.tools.experiment.provenance import commit
    from swarmsplit.tools.studies import results as res
    from swarmsplit.tools.studies.sweep import SweepRequest, validate

    the_plan = res.load_plan(Path(plan))
    out = Path(out)
    unknown = sorted(set(only) - {s.name for s in the_plan.studies})
    named = {p for s in the_plan.studies for p in s.grid.get("preset", [])}
    if set(presets) - named:
        raise ConfigError(f"--preset: {', '.join(sorted(set(presets) - named))} is in no study of {plan}")
    if unknown:
        raise ConfigError(f"--only: {', '.join(unknown)} not in {plan} (it has {[s.name for s in the_plan.studies]})")
    _check_counts(seeds=the_plan.seeds, jobs=jobs or default_jobs(), seed_start=the_plan.seed_start)
    if check or run:
        for s in the_plan.studies:
            if not only or s.name in only:
                validate(
                    SweepRequest(
                        out=out / s.name,
                        grid=s.grid,
                        seeds=s.seeds,
                        seed_start=s.seed_start,
                        fixed=s.fix,
                        controller=res.CONTROLLERS[s.controller],
                    )
                )
    if check:
        parts = res.parts(the_plan, out) if docs else {}
        for page in docs:
            res.refresh_page(Path(page), parts, write=False)
        return None
    if run:
        res.run_plan(
            the_plan, out, jobs=jobs or default_jobs(), only=list(only), presets=list(presets), progress=progress
        )
    parts = res.parts(the_plan, out) if write or docs else {}  # once, for results.md and the pages alike
    written = res.write(the_plan, out, (commit()["commit"] or "unknown")[:7], parts) if write else ()
    written += tuple(Path(page) for page in docs if res.refresh_page(Path(page), parts))
    cells = pd.DataFrame(
        [
            {"controller": k[0], "preset": k[1], "scenario": k[2], "column": k[3], **v}
            for k, v in res.cells(the_plan, out).items()
        ]
    )
    return Results(res.table(the_plan, out), cells, tuple(written))


@dataclasses.dataclass(frozen=True)
class Ablation:
    """An ablation's table: a row per variant (the two presets, each differing field reverted and added)."""

    out: Path
    table: pd.DataFrame


def ablate(
    *,
    out: str | Path,
    preset: str = DEFAULT_PRESET,
    against: str = "paper",
    scenario: str | Path | None = None,
    fix: Mapping[str, Any] | None = None,
    seeds: int = 50,
    seed_start: int = 0,
    jobs: int | None = None,
    dask: str | None = None,
    progress: bool = False,
    check: bool = False,
) -> Ablation | None:
    """What each field in which `preset` and `against` differ is worth (`swarmsplit ablate`): each alone,
    reverted in one and added to the other, beside both, on the same seeds, as one resumable sweep."""
    import tempfile

    from swarmsplit.tools.studies.ablate import AblationRequest, variants
    from swarmsplit.tools.studies.ablate import ablate as run_ablation
    from swarmsplit.tools.studies.sweep import SweepRequest, validate

    req = AblationRequest(
        out=Path(out),
        preset=preset,
        against=against,
        scenario=str(scenario) if scenario else None,
        fixed=dict(fix or {}),
        seeds=seeds,
        seed_start=seed_start,
        jobs=jobs or default_jobs(),
        progress=progress,
        dask=dask,
    )
    _check_counts(seeds=seeds, jobs=req.jobs, seed_start=seed_start)
    if check:
        output_dir(req.out, create=False)
        with tempfile.TemporaryDirectory() as tmp:
            vs = variants(dataclasses.replace(req, out=Path(tmp)))
            validate(
                SweepRequest(
                    out=Path(tmp),
                    grid={"preset": [str(v.path) for v in vs if v.path]},
                    seeds=1,
                    scenario=req.scenario,
                    fixed=req.fixed,
                )
            )
        return None
    return Ablation(req.out, _frame(run_ablation(req)))


@dataclasses.dataclass(frozen=True)
class Study:
    """A search: its trials (one row each, complete or pruned), its report (the best on held-out seeds) and
    the best trial as a preset file."""

    out: Path
    trials: pd.DataFrame
    report: dict[str, Any]

    @property
    def best_preset(self) -> Path:
        return self.out / "best.toml"


def optimize(
    *,
    out: str | Path,
    params: Sequence[str] = (),
    params_file: str | Path | None = None,
    preset: str = DEFAULT_PRESET,
    scenario: str | Path | None = None,
    fix: Mapping[str, Any] | None = None,
    conditions: Sequence[str] = (),
    seeds: int = 20,
    seed_start: int = 0,
    holdout: int = 50,
    holdout_start: int = 1000,
    trials: int = 40,
    jobs: int | None = None,
    sampler: str = "tpe",
    stages: Sequence[int] = (),
    controller: str = DEFAULT_CONTROLLER,
    progress: bool = False,
    check: bool = False,
) -> Study | None:
    """Search preset (or scenario) fields for the highest split rate (`swarmsplit optimize`), resumable; `params`
    as --param takes them (KEY=float:LO:HI ...), `conditions` as --condition (NAME:KEY=VALUE,...)."""
    from swarmsplit.tools.studies.optimize import (
        StudyRequest,
        check_study,
        params_from_toml,
        parse_condition,
        parse_param,
    )
    from swarmsplit.tools.studies.optimize import optimize as run_study

    for name, value in (("seeds", seeds), ("trials", trials), ("holdout", holdout)):
        if not 1 <= value <= MAX_SEEDS:
            raise ConfigError(f"--{name}: expected an integer from 1 to {MAX_SEEDS}, got {value}")
    if seed_start < 0 or holdout_start < 0:
        raise ConfigError("--seed-start and --holdout-start take integers >= 0")
    fields = [parse_param(t) for t in params] + (params_from_toml(str(params_file)) if params_file else [])
    req = StudyRequest(
        out=Path(out),
        params=fields,
        preset=preset,
        scenario=str(scenario) if scenario else None,
        controller=controller,
        fixed=dict(fix or {}),
        seeds=seeds,
        seed_start=seed_start,
        holdout=holdout,
        holdout_start=holdout_start,
        trials=trials,
        jobs=jobs or default_jobs(),
        sampler=sampler,
        progress=progress,
        conditions=[parse_condition(t) for t in conditions],
        stages=list(stages),
    )
    if not 1 <= req.jobs <= MAX_SEEDS:
        raise ConfigError(f"--jobs: expected an integer from 1 to {MAX_SEEDS}, got {req.jobs}")
    if check:
        check_study(req)
        return None
    report = run_study(req)
    return load_study(req.out, report)


def load_study(out: Path, report: dict[str, Any] | None = None) -> Study:
    import pandas as pd

    trials = pd.read_csv(out / "trials.csv") if (out / "trials.csv").exists() else pd.DataFrame()
    if report is None:
        report = json.loads((out / "report.json").read_text()) if (out / "report.json").exists() else {}
    return Study(out, trials, report)


# --------------------------------------------------------------------------- reading back


def load(path: str | Path) -> Run | Sweep | Study | Ablation:
    """A finished run, sweep, study or ablation, read back from its directory (or a run's summary.json)."""
    p = Path(path)
    if p.is_file() and p.name == "summary.json":
        p = p.parent
    if not p.is_dir():
        raise ConfigError(f"{p}: no such directory")
    if (p / "summary.json").exists():
        try:
            return Run(p, read_summary(p), 0 if read_summary(p).completed else 1)
        except (OSError, ValueError) as exc:
            raise ConfigError(f"{p / 'summary.json'}: not a run's summary ({exc})") from None
    if (p / "study.json").exists():
        return load_study(p)
    if (p / "ablation.csv").exists():
        import pandas as pd

        return Ablation(p, pd.read_csv(p / "ablation.csv"))
    if (p / "sweep.json").exists():
        from swarmsplit.tools.studies.sweep import collect, request_of

        rows, agg = collect(request_of(p))
        return Sweep(p, _frame(rows), _frame(agg))
    raise ConfigError(f"{p}: neither a run (summary.json), a sweep (sweep.json), a study nor an ablation")


CONTROLLERS = dict(BUILTIN)  # the short names --controller takes


# --------------------------------------------------------------------------- measuring and reviewing
# What `swarmsplit bench` and `view` do (tools/bench/, tools/review/), with the command's checks.


def _positive(name: str, values: Sequence[int]) -> list[int]:
    if not values or any(not isinstance(v, int) or v < 1 for v in values):
        raise ConfigError(f"{name} {list(values)!r}: expected positive integers")
    return list(values)


def bench(
    *,
    robots: Sequence[int] = (10, 50, 100),
    ticks: int = 300,
    warmup: int = 30,
    repeats: int = 3,
    scaling: Sequence[int] = (10, 100, 1000, 3000),
    preset: str = DEFAULT_PRESET,
    progress: bool = False,
    check: bool = False,
) -> dict[str, Any]:
    """`swarmsplit bench`: lockstep ticks/s, CPU per tick and RSS of the world and N robot processes against
    the bare bus's floor at each N in `robots`, and the world alone at each N in `scaling` (medians of
    `repeats`). Run it on a quiet machine; `check`: validate only (returns {})."""
    robots, scaling = _positive("--robots", robots), _positive("--world-scaling", scaling)
    if ticks < 1 or repeats < 1 or warmup < 0:
        raise ConfigError("--ticks and --repeats take positive integers, --warmup one >= 0")
    if check:
        return {}
    from swarmsplit.tools.bench.system import run_bench

    return run_bench(
        robots=robots, ticks=ticks, warmup=warmup, repeats=repeats, scaling=scaling, preset=preset, progress=progress
    )


def bench_study(
    *,
    robots: Sequence[int] = (10, 50),
    runs: Mapping[int, int] | None = None,
    jobs: int | None = None,
    repeats: int = 3,
    preset: str = DEFAULT_PRESET,
    baseline: str | None = None,
    progress: bool = False,
    check: bool = False,
) -> dict[str, Any]:
    """`swarmsplit bench --study`: runs of the paper's scenario a sweep gets through a minute at each N, from the
    time of sweeps of K and 2K runs (`runs`: N -> K; default 16 at N=10, 4 at N=50, else 160/N), beside the
    code of commit `baseline` when given."""
    robots = _positive("--study-robots", robots)
    given = dict(runs or {})
    if any(not isinstance(k, int) or not isinstance(v, int) or k < 1 or v < 1 for k, v in given.items()):
        raise ConfigError(f"--study-runs {given!r}: expected N=K pairs of positive integers")
    jobs = jobs or default_jobs()
    if repeats < 1 or jobs < 1:
        raise ConfigError("--repeats and --jobs take positive integers")
    if check:
        return {}
    from swarmsplit.tools.bench.study import study_bench

    counts = {10: 16, 50: 4} | given
    return study_bench(
        robots=robots,
        runs={n: counts.get(n, max(2, 160 // n)) for n in robots},
        jobs=jobs,
        repeats=repeats,
        preset=preset,
        baseline=baseline,
        progress=progress,
    )


def bench_soak(
    *,
    robots: int = 50,
    minutes: float = 10.0,
    preset: str = DEFAULT_PRESET,
    progress: bool = False,
    check: bool = False,
) -> dict[str, Any]:
    """`swarmsplit bench --soak`: a long realtime run of `robots` processes, each process's memory sampled."""
    if not (1 <= robots <= 5000 and 0 < minutes <= 24 * 60):
        raise ConfigError("--soak-robots takes 1 to 5000, --soak-minutes a time > 0 (up to a day)")
    if check:
        return {}
    from swarmsplit.tools.bench.soak import soak

    return soak(robots=robots, minutes=minutes, preset=preset, progress=progress)


def bench_recording(
    *,
    robots: Sequence[int] = (100,),
    seconds: float = 30.0,
    repeats: int = 3,
    preset: str = DEFAULT_PRESET,
    robot_view: str = "auto",
    viewer: bool = False,
    keep: str | Path | None = None,
    progress: bool = False,
    check: bool = False,
) -> dict[str, Any]:
    """`swarmsplit bench --recording`: in-process runs with and without the recording at each N, the
    recording's size, and (`viewer`) the web viewer's load and click times on the last one."""
    robots = _positive("--recording-robots", robots)
    if repeats < 1 or not 0 < seconds <= 1e5:
        raise ConfigError("--repeats takes a positive integer, --recording-seconds a time > 0 (up to 1e5)")
    if robot_view not in ("auto", "on", "off"):
        raise ConfigError(f"--robot-view {robot_view!r}: not one of auto, on, off")
    if check:
        return {}
    from swarmsplit.tools.bench.recording import recording_bench

    return recording_bench(
        robots=robots,
        seconds=seconds,
        repeats=repeats,
        preset=preset,
        robot_view=robot_view,
        viewer=viewer,
        keep=Path(keep) if keep else None,
        progress=progress,
    )


def bench_viewer(recordings: Sequence[str | Path], *, check: bool = False) -> dict[str, Any]:
    """`swarmsplit bench --viewer-load`: the web viewer's load and click times on recordings already made."""
    missing = [p for p in recordings if not Path(p).is_file()]
    if not recordings or missing:
        raise ConfigError(f"--viewer-load {missing[0] if missing else ''}: no such recording")
    if check:
        return {}
    from swarmsplit.tools.bench.recording import viewer_bench

    return viewer_bench([Path(p) for p in recordings])


def view(dirs: Sequence[str | Path], *, web: bool = False, port: int = 9090, check: bool = False) -> int:
    """`swarmsplit view`: open the rerun viewer (a native window, or `web` on 127.0.0.1:port) on a run, or on
    several side by side, and wait for it to close; its exit status."""
    import subprocess
    import tempfile

    from swarmsplit.tools.review.viewer import viewer_command, viewing

    with tempfile.TemporaryDirectory(prefix="swarmsplit-view-") as tmp:
        v = viewing([Path(d) for d in dirs], Path(tmp))
        if check:
            return 0
        return subprocess.call(viewer_command(v, web=web, port=port))


def screenshot(dirs: Sequence[str | Path], png: str | Path, *, check: bool = False) -> bool:
    """`swarmsplit view --screenshot`: the web viewer on loopback at the run's end, screenshot into `png` by
    headless Chromium; whether the paper's three panels were all drawn."""
    import tempfile

    from swarmsplit.tools.review.viewer import screenshot_runs, viewing

    with tempfile.TemporaryDirectory(prefix="swarmsplit-view-") as tmp:
        v = viewing([Path(d) for d in dirs], Path(tmp))
        return True if check else screenshot_runs(v, Path(png), Path(tmp))


def figures(run_dir: str | Path) -> list[Path]:
    """The paper's Fig. 4-6 of a finished run, as PNG files in its directory."""
    from swarmsplit.tools.review.figures import make_figures

    return make_figures(Path(run_dir))
