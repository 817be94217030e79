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
import inspect
import json
import shutil
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from swarmsplit.agents.config import CONTROL_PRESETS, load_preset, split_sets
from swarmsplit.agents.interface import BUILTIN, DEFAULT_CONTROLLER, controller_spec
from swarmsplit.runtime.options import defaults_of, make, signature_of
from swarmsplit.runtime.processes import Exit, default_jobs
from swarmsplit.runtime.typed_toml import ConfigError, output_dir
from swarmsplit.tools.options import (
    STUDY_RUNS,
    AblateOptions,
    BenchOptions,
    BenchRecordingOptions,
    BenchScaleOptions,
    BenchSoakOptions,
    BenchStudyOptions,
    ExplainOptions,
    OptimizeOptions,
    ReproduceOptions,
    ResultsOptions,
    RunOptions,
    SweepOptions,
    ViewOptions,
    with_experiment,
)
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

    @functools.cached_property
    def timeseries(self) -> pd.DataFrame:
        """The run over time as a tidy long-form table, a row per tick and quantity (and group): columns `t` (s),
        `tick`, `quantity`, `group` (-1 for the whole swarm; else the group's label, its smallest member id) and
        `value`. Quantities: `polarization`, `groups`, `mean_abs_omega` (rad/s) of the swarm; `size`,
        `polarization` and `heading_deg` (its mean heading, degrees, world frame) of each group. From
        trajectory.npz (`swarmsplit.tools.review.series`)."""
        from swarmsplit.tools.review.series import timeseries

        return timeseries(self.trajectory)  # the trajectory's own error when there is none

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
    for key, value in scenario_fields(
        robots=robots, seed=seed, duration=duration, loss=loss, latency_ms=latency_ms, jitter_ms=jitter_ms
    ).items():
        overrides[key] = value
    return load_scenario(scenario, overrides)


# the run options that are a scenario's field, and which field
SCENARIO_FIELDS = {
    "robots": "run.robots",
    "seed": "run.seed",
    "duration": "run.duration_s",
    "loss": "channel.loss",
    "latency_ms": "channel.latency_ms",
    "jitter_ms": "channel.jitter_ms",
}


def scenario_fields(**values: Any) -> dict[str, Any]:
    """{"run.robots": 20, ...}: the scenario fields the run options set (those given)."""
    return {SCENARIO_FIELDS[k]: v for k, v in values.items() if v is not None}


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


RUN_DEFAULTS = defaults_of(RunOptions)
# what a run made again from its summary takes from it, and so from no option (`from_summary`, `explain`)
AS_MADE = ("scenario", "preset", "controller", "robots", "seed", "duration", "loss", "latency_ms", "jitter_ms")


@dataclasses.dataclass(frozen=True)
class RunPlan:
    """What a run will do, found before anything starts (`plan_run`): its checked options (a replay's files in,
    `out` resolved), its scenario, and what it warns of. `plan.run()` runs it."""

    options: RunOptions
    scenario: Scenario
    warnings: tuple[str, ...] = ()

    @property
    def out(self) -> Path:
        assert self.options.out is not None
        return self.options.out

    @property
    def keywords(self) -> dict[str, Any]:
        """The options as `run`'s keywords: `swarmsplit.run(**plan.keywords)` is the same run."""
        return {f.name: getattr(self.options, f.name) for f in dataclasses.fields(self.options)}

    def run(self, **request: Any) -> Run:
        """Stage the run as planned (the scenario already loaded: one plan per run). `request`: more of the
        launcher's RunRequest fields (`swarmsplit explain` takes every robot's View; the run is the same)."""
        from swarmsplit.tools.experiment.launch import RunRequest
        from swarmsplit.tools.experiment.launch import run as launch

        o = self.options
        if o.experiment is not None:  # the experiment that made the run, beside its outputs
            shutil.copyfile(o.experiment, output_dir(self.out) / "experiment.toml")
        result = launch(
            RunRequest(
                scenario=self.scenario,
                preset=str(o.preset),
                out=self.out,
                record=o.record,
                transport=o.transport,
                progress=o.progress,
                controller=o.controller,
                controller_overrides=controller_overrides(o.set),
                spawn_agents=o.spawn_agents,
                secure=not o.insecure,
                mode=o.mode,
                credentials_dir=o.credentials_dir,
                listen=o.listen,
                connect=o.connect,
                run_id=o.run_id,
                zenoh_config=o.zenoh_config,
                tls_dir=o.tls,
                robot_view=o.robot_view,
                dask=o.dask,
                **request,
            )
        )
        return Run(self.out, result.summary, int(result.exit_code), result.message, self.warnings)


def plan_run(**options: Any) -> RunPlan:
    """The plan of a run with `run`'s keywords (RunOptions); ConfigError for an unknown keyword or bad input."""
    o = make(RunOptions, with_experiment(RunOptions, options, "run"), where="run")
    warnings: list[str] = []
    if o.from_summary is not None:
        given = [k for k in AS_MADE if getattr(o, k) != RUN_DEFAULTS[k]] + (["set"] if o.set else [])
        if given:
            raise ConfigError(f"--from (from_summary) runs a run again as it was: it takes no {', '.join(given)}")
        out, scenario, preset, controller, warnings = replay_of(o.from_summary, o.out)
        o = dataclasses.replace(o, out=out, scenario=scenario, preset=preset, controller=controller, from_summary=None)
    sc = scenario_of(
        o.scenario,
        robots=o.robots,
        seed=o.seed,
        duration=o.duration,
        loss=o.loss,
        latency_ms=o.latency_ms,
        jitter_ms=o.jitter_ms,
        set=o.set,
    )
    o = dataclasses.replace(o, out=o.out if o.out is not None else default_out(sc.run.seed))
    return RunPlan(o, sc, tuple(warnings) + tuple(run_warnings(o, sc)))


def run(**options: Any) -> Run:
    """Stage one run (`swarmsplit run`; with spawn_agents=False, `swarmsplit world`): the world here, the robots
    as OS processes on a zenoh bus (transport="zenoh") or in this process ("inproc"). Returns the finished run,
    whose summary.json, trajectory.npz and run.rrd are in `out`. A run that fails or is interrupted returns too,
    with its exit code and the reason; bad input raises ConfigError. `from_summary`: run a summary.json's run
    again as it was (its scenario and preset), in `out` or beside it. `dask`: the robot processes on the
    workers of the Dask cluster at that address (tools/experiment/placement.py). The keywords are RunOptions'
    (tools/options.py), each as its flag takes it."""
    return plan_run(**options).run()


def check_run(**options: Any) -> Scenario:
    """What `run(...)` would check before it starts anything (`swarmsplit --check run`): the options, the preset
    builds a controller, the robots can be placed, the output directory can be made, the bus configuration loads.
    Returns the scenario; ConfigError naming what is wrong."""
    plan = plan_run(**options)
    check_plan(plan)
    return plan.scenario


def check_plan(plan: RunPlan, *, quick: bool = False) -> None:
    """`check_run` of a plan already made; `quick` leaves out what the run itself does first (build the world,
    reach a Dask scheduler), for the command line to refuse bad input before it says what it will run."""
    from swarmsplit.agents.interface import controller_factory
    from swarmsplit.world.sim import World

    o, sc = plan.options, plan.scenario
    controller_factory(o.controller, str(o.preset), controller_overrides(o.set))(0)
    if not quick:
        World(sc)  # the initial placement (init.square_m) and every model's tables
    output_dir(plan.out, create=False)
    if o.credentials_dir is not None:
        output_dir(o.credentials_dir, flag="--credentials-dir", create=False)
    if o.transport == "zenoh":
        from swarmsplit.runtime.zenoh_session import make_config

        make_config(
            mode="client" if o.connect else "router",
            connect=[o.connect] if o.connect else [],
            listen=[o.listen] if o.listen and not o.connect else [],
            config_file=o.zenoh_config,
            tls_dir=o.tls,
        )
    if o.dask is not None and not quick:
        from swarmsplit.tools.experiment.placement import DaskRobots

        DaskRobots(o.dask).client.close()  # the scheduler answers and has workers


def run_warnings(o: RunOptions, sc: Scenario) -> list[str]:
    """What a run can do but cannot answer, said before it starts (stderr; the run is the same): a run that ends
    before its stimulus ends has no split to test, a control's preset under the paper's controller is no method,
    and one of many robot processes on few cores runs slowly."""
    import os

    from swarmsplit.world.metrics import STABLE_WINDOW_S

    out = []
    stim = sc.stimulus
    if sc.run.duration_s < stim.t_on:
        out.append(
            f"the run ends at {sc.run.duration_s:g} s, before the stimulus starts (stimulus.t_on {stim.t_on:g} "
            "s): it cannot split"
        )
    elif sc.run.duration_s < stim.t_off + STABLE_WINDOW_S:
        out.append(
            f"the run ends at {sc.run.duration_s:g} s, before the split can be judged: the criterion needs "
            f"the stimulus over (stimulus.t_off {stim.t_off:g} s) and {STABLE_WINDOW_S:g} s more, "
            f"--duration {stim.t_off + STABLE_WINDOW_S:g} or longer"
        )
    meant = CONTROL_PRESETS.get(str(o.preset))
    if meant and controller_spec(o.controller) != BUILTIN[meant]:
        out.append(
            f"preset {o.preset} was searched for --controller {meant} (a control: the pairing term off); with "
            f"{o.controller} it is a preset no search made"
        )
    cores = os.cpu_count() or 1
    if o.transport == "zenoh" and o.spawn_agents and o.dask is None and sc.run.robots > ROBOTS_PER_CORE * cores:
        out.append(
            f"{sc.run.robots} robot processes on {cores} cores: each tick waits for every one, about "
            f"{sc.run.robots / (ROBOTS_PER_CORE * cores):.0f}x slower than real time and more "
            "(docs/performance.md); --transport inproc runs the same run in this process"
        )
    return out


ROBOTS_PER_CORE = 50  # robot processes a core keeps up with in lockstep at real time (docs/performance.md)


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


def reproduce(*, check: bool = False, **options: Any) -> Reproduction | None:
    """`swarmsplit reproduce`: `seeds` runs of the scenario in process (a sweep in OUT/batch), their split rate,
    then the first that split run again with `transport` (robot processes by default) and recorded in
    OUT/run, with Fig. 4-6 and a rerun blueprint of the paper's panels. The keywords are ReproduceOptions';
    `check`: refuse every bad option (those of the run shown too) and run nothing."""
    from swarmsplit.tools.review.figures import make_figures
    from swarmsplit.tools.studies.sweep import wilson
    from swarmsplit.world.recording import save_paper_blueprint

    o = make(ReproduceOptions, options, where="reproduce")

    def shown_run(**more: Any) -> dict[str, Any]:
        """The options of the run shown, one seed of the batch run again (checked alike before the batch)."""
        return dict(
            scenario=o.scenario,
            preset=o.preset,
            controller=o.controller,
            robots=o.robots,
            duration=o.duration,
            loss=o.loss,
            latency_ms=o.latency_ms,
            jitter_ms=o.jitter_ms,
            set=o.set,
            out=o.out / "run",
            transport=o.transport,
            **more,
        )

    if check:
        check_run(**shown_run())
        return None
    fields = scenario_fields(
        robots=o.robots, duration=o.duration, loss=o.loss, latency_ms=o.latency_ms, jitter_ms=o.jitter_ms
    )
    batch = sweep(
        out=o.out / "batch",
        seeds=o.seeds,
        seed_start=o.seed_start,
        preset=o.preset,
        scenario=o.scenario,
        fix={**fields, **(o.set or {})},
        controller=o.controller,
        jobs=o.jobs,
        progress=o.progress,
    )
    assert batch is not None
    runs = batch.runs.sort_values("seed")
    k, n = int(runs["split"].sum()), len(runs)
    split_seeds = runs.loc[runs["split"].astype(bool), "seed"].tolist()
    shown = int(split_seeds[0]) if split_seeds else o.seed_start
    again = run(**shown_run(seed=shown, record=True, robot_view=o.robot_view, progress=o.progress))
    figures: tuple[Path, ...] = ()
    if again.exit_code == 0:
        figures = tuple(make_figures(again.out))
        save_paper_blueprint(again.out / "reproduce.rbl")
    return Reproduction(o.out, k, n, wilson(k, n), (o.seed_start, o.seed_start + o.seeds - 1), shown, again, figures)


EXPLAIN_MAX_ROBOTS = 200  # explain keeps every robot's View of every tick in memory


@dataclasses.dataclass(frozen=True)
class Explanation:
    """Why one run split or did not (`explain`): the run made again with every robot's view, its summary, its
    story in lines (who followed each stimulated robot and when each left, where the chains of leaders end at t_off,
    when the groups parted and met again), the figure of it, and what may make it differ from the run it explains."""

    out: Path
    summary: RunSummary
    lines: tuple[str, ...]
    figure: Path | None  # None when the run did not complete
    warnings: tuple[str, ...] = ()
    title: str = ""  # the run in a few words: preset (and the fields set on it), scenario, seed, robots
    exit_code: int = Exit.OK  # the run's, when it did not complete: 130 interrupted, 1 failed

    @property
    def text(self) -> str:
        return "\n".join(self.lines)


@dataclasses.dataclass(frozen=True)
class StudyExplanation:
    """`explain` of a study's directory: a row per run made again (`table`: the run's directory under cells/, its
    combination, seed and outcome, and what its Story says: the robots each stimulated robot leads 1 s after t_on
    and at t_off, the robots in no chain of leaders or in a loop at t_off, the groups' sizes at t_off and at the
    end, when the stimulated robots' groups parted and met again), as markdown too (`markdown`, table.md in `out`),
    and counted by combination (`by_combination`: the runs, their outcomes, how many were one group at t_off, the
    robots in no chain of leaders or in a loop then, the runs that ended with a robot alone); parted.png in `out`
    draws when each run's stimulated robots' groups first parted, against t_off."""

    out: Path
    table: pd.DataFrame
    markdown: str
    warnings: tuple[str, ...] = ()
    by_combination: pd.DataFrame | None = None  # the rows counted by combination (by_combination.csv in `out`)


def explain(*, check: bool = False, **options: Any) -> Explanation | StudyExplanation | None:
    """`swarmsplit explain`: a run made again in this process with every robot's View of every tick (a run's
    directory `run`, as it was made; or the run the other keywords describe, as `run` takes them), and why it split
    or did not, in lines and in a figure (explain.png and explain.md in `out`, beside the run's summary.json and
    trajectory.npz). With a study's directory as `run` (a sweep's: its cells/, or its sweep.json and results.csv
    alone, as a committed study keeps them), each of its runs that did not split (`all_runs`: every one) made again
    so, a row each of a StudyExplanation; `STUDY/cells/NAME` is one of its runs, made again from sweep.json when
    its directory is not there. The keywords are ExplainOptions'; `check`: refuse every bad option and run
    nothing."""
    from swarmsplit.tools.review import explain as review

    o = make(ExplainOptions, options, where="explain")
    kw: dict[str, Any] = {k: getattr(o, k) for k in AS_MADE}
    made: _Made | None = None
    label: dict[str, Any] = {}  # how the summary names the preset (a run made from files names its own)
    if o.run is not None:
        given = [k for k in AS_MADE if kw[k] != RUN_DEFAULTS[k]] + (["set"] if o.set else [])
        if given:
            raise ConfigError(f"explain {o.run}: a run is made again as it was: it takes no {', '.join(given)}")
        if (o.run / "cells").is_dir() or (o.run / "sweep.json").is_file():
            return _explain_study(o, check=check)
    for name, given in (("all_runs", o.all_runs), ("jobs", o.jobs is not None), ("where", bool(o.where))):
        if given:
            raise ConfigError(f"explain: {name} (--{name.replace('_', '-')}) is for a study's directory")
    overrides: dict[str, Any] | None = None  # the fields set on the preset, for the title (default the summary's)
    found = None if o.run is None else _study_cell(o.run)
    if found is not None:  # a study's run that is not kept: made from its sweep.json
        from swarmsplit.tools.studies.sweep import cell_run

        req, cell, row = found
        run_kw = cell_run(req, cell)
        overrides = controller_overrides(run_kw["set"])
        out = o.out or req.out / "explain" / cell.name
        plan = plan_run(**run_kw, out=out, transport="inproc", record=False)
        warned = [] if row is None else _commit_warnings([row.get("commit", "")])
        if row is None:
            warned.append(f"{req.out / 'results.csv'} has no row of {cell.name}: nothing to check the run against")
        plan = dataclasses.replace(plan, warnings=plan.warnings + tuple(warned))
        made = None if row is None else _Made.of_row(row)
    elif o.run is not None:
        path = o.run / "summary.json" if o.run.is_dir() else o.run
        try:
            summary = read_summary(path)
        except (OSError, ValueError) as exc:
            raise ConfigError(f"explain {o.run}: expected a run's directory or its summary.json ({exc})") from None
        plan = plan_run(from_summary=path, out=o.out or path.parent / "explain", transport="inproc", record=False)
        made, overrides, label = (
            _Made.of_summary(summary),
            summary.controller_overrides,
            {"preset_label": summary.preset},
        )
    else:
        plan = plan_run(**kw, set=o.set, out=o.out, transport="inproc", record=False)
        if o.out is None:
            out = plan.out.with_name(plan.out.name + "-explain")
            plan = dataclasses.replace(plan, options=dataclasses.replace(plan.options, out=out))
    plan = dataclasses.replace(plan, options=dataclasses.replace(plan.options, progress=o.progress))
    sc = plan.scenario
    _views_fit("explain:", sc.run.robots)
    if o.window is not None and o.window[0] >= sc.run.duration_s:
        raise ConfigError(f"explain: window {o.window[0]:g},{o.window[1]:g}: starts after the run's end")
    check_plan(plan, quick=not check)
    if check:
        return None
    try:
        vr = review.run_with_views(plan, **label)
    except review.Incomplete as exc:  # what it had run is in its summary.json, too little to draw
        lines = (f"{exc}: nothing to explain",)
        return Explanation(plan.out, exc.summary, lines, None, plan.warnings, exit_code=exc.exit_code)
    warnings = list(plan.warnings)
    if made is not None and (differs := made.differs(vr.summary)):
        warnings.append(differs)
    s = vr.summary
    heading = review.title(s, overrides)
    lines = tuple(review.report(vr))
    figure = review.figure(vr, plan.out / "explain.png", o.window, heading)
    head = f"# {heading}: {s.outcome}"
    said = [*(f"- warning: {w}" for w in warnings), *(f"- {line}" for line in lines)]
    body = [head, "", *said, "", f"![the robots' own view]({figure.name})", ""]
    (plan.out / "explain.md").write_text("\n".join(body))
    return Explanation(plan.out, s, lines, figure, tuple(warnings), heading)


@dataclasses.dataclass(frozen=True)
class _Made:
    """How a run ended as it was made, to check the run made again against: its summary's outcome and final
    groups, or a study's results.csv row's outcome and group sizes (an older row may lack the outcome)."""

    outcome: str | None
    groups: list[list[int]] | None = None
    sizes: str | None = None

    @classmethod
    def of_summary(cls, s: RunSummary) -> _Made:
        return cls(s.outcome, groups=s.final_groups)

    @classmethod
    def of_row(cls, row: Mapping[str, str]) -> _Made:
        return cls(row.get("outcome") or None, sizes=row.get("final_group_sizes") or None)

    def differs(self, again: RunSummary) -> str | None:
        """What the run made again ends in, when it is not how this run ended; None when it ends as it did."""
        from swarmsplit.tools.studies.sweep import group_sizes

        was = [] if self.outcome is None else [(self.outcome, again.outcome)]
        if self.groups is not None:
            was.append((self.groups, again.final_groups))
        if self.sizes is not None:
            was.append((self.sizes, group_sizes(again.final_groups)))
        if all(a == b for a, b in was):
            return None
        ended = self.groups if self.groups is not None else f"groups of {self.sizes}"
        return (
            f"made again, the run ends {again.outcome} in {again.final_groups}, not {self.outcome or ''} in "
            f"{ended} as it did: this explains the run made again"
        )


def _commit_warnings(commits: Sequence[str]) -> list[str]:
    """What a study's runs made again from its sweep.json may differ by: the commits its rows name, when this
    code is not one of them (the warning a run made again from its summary gives, `replay_of`, which reads the
    commit alone)."""
    from swarmsplit.tools.experiment.provenance import commit

    now = commit()["commit"] or ""
    made = sorted({c.removesuffix("+dirty") for c in commits if c})
    other = [c for c in made if not now.startswith(c)]
    if not other:
        return []
    return [f"its runs were made at commit {', '.join(other)}, this code is another: a run may differ"]


def _study_cell(path: Path) -> tuple[Any, Any, dict[str, str] | None] | None:
    """`STUDY/cells/NAME` with no run kept there but a sweep.json in STUDY: the sweep's request, the cell, and its
    results.csv row (None if it has none); None for any other path."""
    from swarmsplit.tools.studies.sweep import cell_named, read_rows, request_of, row_cell

    study = path.parent.parent
    if (path / "summary.json").exists() or path.parent.name != "cells" or not (study / "sweep.json").is_file():
        return None
    req = request_of(study)
    cell = cell_named(req, path.name)
    rows = read_rows(study / "results.csv") if (study / "results.csv").is_file() else []
    return req, cell, next((r for r in rows if row_cell(r) == cell.name), None)


def _explain_study(o: Any, *, check: bool) -> StudyExplanation | None:
    """`explain` of a study: its runs made again on `jobs` worker processes (`_explain_cell`), a row each. The
    runs are those kept in its cells/, or, where it keeps none (a committed study), its results.csv's rows, each
    made again from its sweep.json."""
    import pandas as pd

    from swarmsplit.runtime.progress import progress
    from swarmsplit.tools.review import explain as review

    assert o.run is not None
    if o.window is not None:
        raise ConfigError(f"explain {o.run}: window: a study's table has no figure (explain one of its runs)")
    made, said = _study_runs(o.run)
    made = _where(made, o.where or {}, o.run)
    chosen = [m for m in made if o.all_runs or not m[1]]
    for *_, robots in chosen:
        _views_fit(f"explain {o.run}: a run of", robots)
    out = o.out or o.run / "explain"
    output_dir(out, create=False)
    if check:
        return None
    from concurrent.futures import FIRST_COMPLETED, wait

    from swarmsplit.tools.studies.sweep import CellRunner

    done: dict[int, dict[str, Any]] = {}
    interrupted = False
    with progress(total=len(chosen), desc="explain", unit="run", enabled=o.progress) as bar:
        try:
            with CellRunner(min(o.jobs or default_jobs(), len(chosen) or 1)) as runner:
                pending = {runner.submit(_explain_cell, *work): i for i, (work, *_) in enumerate(chosen)}
                while pending:
                    finished, _ = wait(pending, return_when=FIRST_COMPLETED)
                    for fut in finished:
                        row, warned, code = fut.result()
                        done[pending.pop(fut)] = row
                        said += [w for w in warned if w not in said]
                        interrupted = interrupted or code == Exit.INTERRUPTED
                        bar.update(1)
                    if interrupted:  # a run caught Ctrl-C: the rows so far, the workers stopped
                        raise KeyboardInterrupt
        except KeyboardInterrupt:
            interrupted = True
    rows = [done[i] for i in sorted(done)]
    table = pd.DataFrame(rows)
    keys = [k for k in (chosen[0][0][1] if chosen else {}) if k not in ("run", "seed", "outcome")]
    counted = pd.DataFrame(review.by_combination(rows, keys))
    having = ", ".join(f"{k}={v}" for k, v in (o.where or {}).items())
    having = f" with {having}" if having else ""
    which = "" if o.all_runs else ", those that did not split"
    output_dir(out)
    table.to_csv(out / "table.csv", index=False)
    counted.to_csv(out / "by_combination.csv", index=False)
    drawn = review.parted_figure(rows, keys, out)  # parted.png
    parted = [f"![when the stimulated robots' groups parted]({drawn.name})", ""] if drawn is not None else []
    lines = [
        f"# {o.run}: {len(rows)} of its {len(made)} runs{having} made again{which}"
        + (f" (interrupted: {len(chosen) - len(rows)} not made)" if interrupted else ""),
        "",
        *(f"- warning: {w}" for w in said),
        "",
        *(["## By combination", "", review.markdown(counted), "", *parted, "## Each run", ""] if len(table) else []),
        review.markdown(table) if len(table) else "(no run was made again)",
        "",
        f"One of them, drawn: `swarmsplit explain {o.run}/cells/RUN`.",
        "",
    ]
    (out / "table.md").write_text("\n".join(lines))
    if interrupted:
        raise KeyboardInterrupt  # the table of the runs made before it is written
    return StudyExplanation(out, table, "\n".join(lines), tuple(said), counted)


def _study_runs(study: Path) -> tuple[list[tuple[tuple[Any, ...], bool, int]], list[str]]:
    """A study's runs, in its cells' order, each as (the arguments of `_explain_cell`, whether it split, its
    robots), and what making them again warns of: the runs in its cells/, or else its results.csv's rows, made
    from its sweep.json (ConfigError when it has neither, or a row is no cell of the sweep)."""
    from swarmsplit.tools.studies.sweep import _true, cell_run, cells_of, read_rows, request_of, row_cell

    paths = sorted((study / "cells").glob("*/summary.json"))
    if paths:
        runs = []
        for p in paths:
            s = read_summary(p)
            head = {"run": p.parent.name, **dict((s.sweep_cell or {}).get("combo") or {}), "seed": s.seed}
            work = ({"from_summary": p}, {**head, "outcome": s.outcome}, _Made.of_summary(s), s.preset)
            runs.append((work, s.split, s.robots))
        return runs, []
    if not (study / "results.csv").is_file():
        what = "no run in its cells/ yet" if (study / "cells").is_dir() else "neither cells/ nor results.csv"
        raise ConfigError(f"explain {study}: {what}")
    req = request_of(study)
    rows = read_rows(study / "results.csv")
    cells = {c.name: c for c in cells_of(req)}
    runs = []
    for r in sorted(rows, key=row_cell):
        cell = cells.get(row_cell(r))
        if cell is None:
            raise ConfigError(
                f"explain {study}: results.csv's row of combo_id {r.get('combo_id')}, seed {r.get('seed')} is no "
                "cell of its sweep.json"
            )
        kw = cell_run(req, cell)
        robots = scenario_of(kw["scenario"], set=kw["set"]).run.robots
        head = {"run": cell.name, **dict(cell.combo), "seed": cell.seed, "outcome": r.get("outcome") or None}
        runs.append(((kw, head, _Made.of_row(r), None), _true(r.get("split")), robots))
    return runs, _commit_warnings([r.get("commit", "") for r in rows])


def _where(runs: list[Any], where: Mapping[str, Any], study: Path) -> list[Any]:
    """The runs of `_study_runs` whose table columns hold `where`'s values (a value as its column reads, or as
    its text); ConfigError naming a key no run has or a value none holds, with those they have."""
    for key, value in where.items():
        heads = [work[1] for work, *_ in runs]
        if not any(key in h for h in heads):
            columns = sorted({k for h in heads for k in h})
            raise ConfigError(f"explain {study}: --where {key}: no such column (its runs have: {', '.join(columns)})")
        kept = [r for r in runs if key in r[0][1] and _holds(r[0][1][key], value)]
        if not kept:
            seen = sorted({str(h.get(key)) for h in heads})
            some = ", ".join(seen[:10]) + (f", ... ({len(seen)} values)" if len(seen) > 10 else "")
            raise ConfigError(f"explain {study}: --where {key}={value}: no run has it ({key} is {some})")
        runs = kept
    return runs


def _holds(have: Any, want: Any) -> bool:
    return have == want or str(have) == str(want)


def _views_fit(where: str, robots: int) -> None:
    """Refuse a run too large for `explain`, which keeps every robot's View of every tick in memory."""
    if robots > EXPLAIN_MAX_ROBOTS:
        raise ConfigError(
            f"{where} {robots} robots: it keeps every robot's view of every tick, up to {EXPLAIN_MAX_ROBOTS}"
        )


def _explain_cell(
    run: dict[str, Any], head: dict[str, Any], made: _Made, preset_label: str | None
) -> tuple[dict[str, Any], list[str], int]:
    """One run of a study made again with its robots' view (on a worker of `explain`): `run` is `plan_run`'s
    keywords (a kept run's summary, or a cell's run from sweep.json); its row of the table (`head` and what its
    Story says), what its replay warns of, and its exit code (130 when Ctrl-C reached it)."""
    import tempfile

    from swarmsplit.tools.review import explain as review

    label = {} if preset_label is None else {"preset_label": preset_label}
    with tempfile.TemporaryDirectory() as tmp:
        plan = plan_run(**run, out=Path(tmp) / "run", transport="inproc", record=False)
        try:
            vr = review.run_with_views(plan, **label)
        except review.Incomplete as exc:
            return {**head, "made_again": str(exc)}, list(plan.warnings), exc.exit_code
    same = made.differs(vr.summary) is None
    row = {**head, **review.row(review.story(vr)), "made_again": "same" if same else "differs"}
    return row, list(plan.warnings), Exit.OK


def measured_rate(summary: RunSummary) -> dict[str, Any] | None:
    """The split rate measured for a run's cell (docs/results.md, from tools/experiment/rates.json): its named
    preset with the paper's controller, on its named scenario, both as packaged and as measured (no field set, the
    scenario's robots and stimulus); None for a run that differs from every measured cell in anything but its
    seed."""
    from swarmsplit.agents.config import PRESETS, load_preset, with_added_fields
    from swarmsplit.runtime.typed_toml import to_dict
    from swarmsplit.tools.experiment.rates import rate_of
    from swarmsplit.tools.options import SCENARIOS
    from swarmsplit.world.scenario import load_scenario

    s = summary
    if s.preset not in PRESETS or s.scenario not in SCENARIOS or s.controller != DEFAULT_CONTROLLER:
        return None
    if s.controller_overrides or s.mode != "lockstep":
        return None
    as_measured = json.loads(json.dumps(to_dict(load_scenario(s.scenario))))
    mine = json.loads(json.dumps(s.scenario_config))
    as_measured["run"].pop("seed", None)
    mine.get("run", {}).pop("seed", None)
    now = json.loads(json.dumps(to_dict(load_preset(s.preset))))
    if mine != as_measured or with_added_fields(s.controller_config) != now:
        return None
    return rate_of(s.preset, s.scenario)


# --------------------------------------------------------------------------- many runs


@dataclasses.dataclass(frozen=True)
class Sweep:
    """A sweep's tables: `runs` one row per run (every varied field, the seed, every scalar of its summary),
    `rates` one row per combination (its split rate and 95 % Wilson interval, its failures by outcome)."""

    out: Path
    runs: pd.DataFrame
    rates: pd.DataFrame
    failed: int = 0

    @functools.cached_property
    def timeseries(self) -> pd.DataFrame:
        """Every run's time series (`Run.timeseries`) that kept its trajectory (a sweep with record=True), with the
        run's varied fields, seed and `run_dir` as columns; empty when no run kept one (a sweep keeps only the
        summary of each run unless told)."""
        import numpy as np
        import pandas as pd

        from swarmsplit.tools.review.series import timeseries

        parts = []
        keys = [c for c in self.runs.columns if c in self._varied()] + ["seed", "run_dir"]
        for _, row in self.runs.iterrows():
            path = Path(row["run_dir"]) / "trajectory.npz"
            if path.is_file():
                with np.load(path) as data:
                    part = timeseries({k: data[k] for k in data.files})
                parts.append(part.assign(**{k: [row[k]] * len(part) for k in keys}))
        return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()

    def _varied(self) -> list[str]:
        from swarmsplit.tools.studies.sweep import request_of

        return list(request_of(self.out).grid)


def _path_arg(value: Any, name: str) -> Path:
    """A path argument as a Python caller gives it: a str or a PathLike, not empty; ConfigError naming `name`."""
    import os

    if not isinstance(value, str | os.PathLike) or not str(value).strip():
        raise ConfigError(f"{name}: expected a path, got {value!r}")
    return Path(value)


def _paths_arg(values: Any, name: str) -> list[Path]:
    """One path or a list of them (a string is one path, not its letters)."""
    items = [values] if isinstance(values, str | Path) else values
    if not isinstance(items, list | tuple) or not items:
        raise ConfigError(f"{name}: expected a path or a list of paths, got {values!r}")
    return [_path_arg(v, name) for v in items]


def _frame(rows: Sequence[Mapping[str, Any]]) -> pd.DataFrame:
    import pandas as pd

    return pd.DataFrame(list(rows))


def _runs_frame(rows: Sequence[Mapping[str, Any]], out: Path) -> pd.DataFrame:
    """A sweep's runs as a table: every CSV column, the final groups' sizes as integers (largest first: `group_sizes`
    a tuple, `largest_group`, `smallest_group`) and each run's directory (`run_dir`, where its summary is)."""
    frame = _frame(rows)
    if frame.empty:
        return frame
    sizes = [tuple(int(x) for x in str(v).split("-") if x) for v in frame["final_group_sizes"]]
    frame["group_sizes"] = sizes
    frame["largest_group"] = [max(t, default=0) for t in sizes]
    frame["smallest_group"] = [min(t, default=0) for t in sizes]
    frame["run_dir"] = [
        out / "cells" / f"{c}-s{seed}" for c, seed in zip(frame["combo_id"], frame["seed"], strict=True)
    ]
    return frame


def sweep(*, check: bool = False, **options: Any) -> Sweep | None:
    """Every combination of the `grid`'s values (field -> values; `preset` and `scenario` may be keys) times
    `seeds` seeds (`swarmsplit sweep`), in parallel, resumable: finished runs in OUT/cells are never run again.
    The keywords are SweepOptions'. With check=True only validates (returns None)."""
    from swarmsplit.tools.studies.sweep import SweepRequest, validate
    from swarmsplit.tools.studies.sweep import sweep as run_sweep

    o = make(SweepOptions, with_experiment(SweepOptions, options, "sweep"), where="sweep")
    req = SweepRequest(
        out=o.out,
        grid=dict(o.grid or {}),
        seeds=o.seeds,
        seed_start=o.seed_start,
        jobs=o.jobs or default_jobs(),
        preset=str(o.preset),
        scenario=str(o.scenario) if o.scenario else None,
        fixed=dict(o.fix or {}),
        transport=o.transport,
        record=o.record,
        progress=o.progress,
        controller=o.controller,
        dask=o.dask,
        conditions=dict(o.conditions or {}),
    )
    if check:
        output_dir(req.out, create=False)
        validate(req)
        return None
    if o.experiment is not None:  # the experiment that made the sweep, beside its tables
        validate(req)
        shutil.copyfile(o.experiment, output_dir(req.out) / "experiment.toml")
    rows, agg, failed = run_sweep(req)
    return Sweep(req.out, _runs_frame(rows, req.out), _frame(agg), failed)


def table(dirs: Sequence[str | Path]) -> str:
    """One markdown table of several sweeps (`swarmsplit table`): a row per combination of each."""
    from swarmsplit.tools.studies.sweep import combined_table

    return combined_table(_paths_arg(dirs, "dirs"))


@dataclasses.dataclass(frozen=True)
class Results:
    """The headline table (markdown) of a results plan's studies, and the files written (`swarmsplit results`)."""

    table: str
    cells: pd.DataFrame  # one row per (controller, preset, scenario, column): splits, runs, interval, failures
    written: tuple[Path, ...] = ()


def results(*, check: bool = False, **options: Any) -> Results | None:
    """The headline studies (`swarmsplit results`): with run=True every study of the plan not finished runs
    (resumable sweeps in OUT/<name>); the table is read from their aggregate.csv; write=True writes
    OUT/results.md and the rates `swarmsplit run` quotes; each page of `docs` has its generated blocks
    (`<!-- swarmsplit results: NAME -->`) replaced by the tables they name, and is listed in `written` when one
    changed. With check=True only validates (returns None). The keywords are ResultsOptions'."""
    import pandas as pd

    from swarmsplit.tools.experiment.provenance import commit
    from swarmsplit.tools.studies import results as res
    from swarmsplit.tools.studies.sweep import SweepRequest, validate

    o = make(ResultsOptions, options, where="results")
    plan, out, only, presets, jobs, docs = o.plan, o.out, o.only, o.presets, o.jobs, o.docs
    run, write, progress = o.run, o.write, o.progress
    the_plan = res.load_plan(plan)
    unknown = sorted(set(only) - {s.name for s in the_plan.every_study})
    named = {p for s in the_plan.every_study for p in s.grid.get("preset", [])}
    if set(presets) - named:
        raise ConfigError(f"--preset: {', '.join(sorted(set(presets) - named))} is in no study of {plan}")
    if unknown:
        names = [s.name for s in the_plan.every_study]
        raise ConfigError(f"--only: {', '.join(unknown)} not in {plan} (it has {names})")
    if check or run:
        for s in the_plan.every_study:
            if not only or s.name in only:
                validate(
                    SweepRequest(
                        out=out / s.name,
                        grid=s.grid,
                        seeds=s.seeds,
                        seed_start=s.seed_start,
                        fixed=s.fix,
                        controller=res.CONTROLLERS[s.controller],
                        conditions=dict(s.conditions or {}),
                    )
                )
    if check:
        parts = res.parts(the_plan, out) if docs else {}
        for page in docs:
            res.refresh_page(Path(page), parts, write=False, leave=res.other_plans_blocks(the_plan))
        return None
    if run:
        res.run_plan(
            the_plan, out, jobs=jobs or default_jobs(), only=list(only), presets=list(presets), progress=progress
        )
    parts = res.parts(the_plan, out) if write or docs else {}  # once, for results.md and the pages alike
    written = res.write(the_plan, out, (commit()["commit"] or "unknown")[:7], parts) if write else ()
    leave = res.other_plans_blocks(the_plan)
    written += tuple(Path(page) for page in docs if res.refresh_page(Path(page), parts, leave=leave))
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


def ablate(*, check: bool = False, **options: Any) -> Ablation | None:
    """What each field in which `preset` and `against` differ is worth (`swarmsplit ablate`): each alone,
    reverted in one and added to the other, beside both, on the same seeds, as one resumable sweep. The
    keywords are AblateOptions'."""
    import tempfile

    from swarmsplit.tools.studies.ablate import AblationRequest, variants
    from swarmsplit.tools.studies.ablate import ablate as run_ablation
    from swarmsplit.tools.studies.sweep import SweepRequest, validate

    o = make(AblateOptions, options, where="ablate")
    req = AblationRequest(
        out=o.out,
        preset=str(o.preset),
        against=str(o.against),
        scenario=str(o.scenario) if o.scenario else None,
        fixed=dict(o.fix or {}),
        seeds=o.seeds,
        seed_start=o.seed_start,
        jobs=o.jobs or default_jobs(),
        progress=o.progress,
        dask=o.dask,
        conditions=sweep_conditions(o.conditions),
    )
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
                    conditions=req.conditions,
                )
            )
        return None
    return Ablation(req.out, _frame(run_ablation(req)))


def sweep_conditions(texts: Sequence[str]) -> dict[str, dict[str, Any]]:
    """`--condition NAME:[scenario=S,]KEY=VALUE,...` strings as a sweep's conditions: {name: {field: value}}."""
    from swarmsplit.tools.studies.optimize import parse_condition

    out: dict[str, dict[str, Any]] = {}
    for text in texts:
        c = parse_condition(text)
        if c.name in out:
            raise ConfigError(f"--condition {c.name}: given twice")
        out[c.name] = {**({"scenario": c.scenario} if c.scenario else {}), **c.fixed}
    return out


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


def optimize(*, check: bool = False, **options: Any) -> Study | None:
    """Search preset (or scenario) fields for the highest split rate (`swarmsplit optimize`), resumable; `params`
    as --param takes them (KEY=float:LO:HI ...), `conditions` as --condition (NAME:KEY=VALUE,...). The keywords
    are OptimizeOptions'."""
    from swarmsplit.tools.studies.optimize import (
        StudyRequest,
        check_study,
        params_from_toml,
        parse_condition,
        parse_param,
    )
    from swarmsplit.tools.studies.optimize import optimize as run_study

    o = make(OptimizeOptions, options, where="optimize")
    fields = [parse_param(t) for t in o.params] + (params_from_toml(str(o.params_file)) if o.params_file else [])
    req = StudyRequest(
        out=o.out,
        params=fields,
        preset=str(o.preset),
        scenario=str(o.scenario) if o.scenario else None,
        controller=o.controller,
        fixed=dict(o.fix or {}),
        seeds=o.seeds,
        seed_start=o.seed_start,
        holdout=o.holdout,
        holdout_start=o.holdout_start,
        trials=o.trials,
        jobs=o.jobs or default_jobs(),
        sampler=o.sampler,
        progress=o.progress,
        conditions=[parse_condition(t) for t in o.conditions],
        stages=list(o.stages),
        starts=[str(p) for p in o.starts],
    )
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
    p = _path_arg(path, "path")
    if p.is_file():
        if p.name != "summary.json":
            raise ConfigError(
                f"{p}: a file; load takes a run's, sweep's, study's or ablation's directory, or a run's summary.json"
            )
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
        return Sweep(p, _runs_frame(rows, p), _frame(agg))
    raise ConfigError(f"{p}: neither a run (summary.json), a sweep (sweep.json), a study nor an ablation")


# --------------------------------------------------------------------------- measuring and reviewing
# What `swarmsplit bench` and `view` do (tools/bench/, tools/review/), with the command's checks.


def bench(*, check: bool = False, **options: Any) -> dict[str, Any]:
    """`swarmsplit bench`: lockstep ticks/s, CPU per tick and RSS of the world and N robot processes against
    the bare bus's floor at each N in `robots`, and the world alone at each N in `scaling` (medians of
    `repeats`). Run it on a quiet machine; `check`: validate only (returns {})."""
    o = make(BenchOptions, options, where="bench")
    load_preset(str(o.preset))  # a preset that is no preset refused before anything is measured
    if o.zenoh_config is not None:
        from swarmsplit.runtime.zenoh_session import make_config

        make_config(mode="router", config_file=o.zenoh_config)  # a file zenoh cannot read refused now
    if check:
        return {}
    from swarmsplit.tools.bench.system import run_bench

    return run_bench(
        robots=list(o.robots),
        ticks=o.ticks,
        warmup=o.warmup,
        repeats=o.repeats,
        scaling=list(o.scaling),
        preset=o.preset,
        zenoh_config=o.zenoh_config,
        progress=o.progress,
    )


def bench_study(*, check: bool = False, **options: Any) -> dict[str, Any]:
    """`swarmsplit bench --study`: runs of the paper's scenario a sweep gets through a minute at each N, from the
    time of sweeps of K and 2K runs (`runs`: N -> K; default 16 at N=10, 4 at N=50, else 160/N), beside the
    code of commit `baseline` when given."""
    o = make(BenchStudyOptions, options, where="bench_study")
    load_preset(str(o.preset))  # a preset that is no preset refused before anything is measured
    if o.baseline is not None:
        import subprocess

        known = subprocess.run(
            ["git", "rev-parse", "--verify", "--quiet", f"{o.baseline}^{{commit}}"], capture_output=True, text=True
        )
        if known.returncode != 0:
            raise ConfigError(f"--baseline {o.baseline}: not a commit of this repository (git rev-parse)")
    if check:
        return {}
    from swarmsplit.tools.bench.study import study_bench

    counts = STUDY_RUNS | dict(o.runs or {})
    return study_bench(
        robots=list(o.robots),
        runs={n: counts.get(n, max(2, 160 // n)) for n in o.robots},
        jobs=o.jobs or default_jobs(),
        repeats=o.repeats,
        preset=o.preset,
        baseline=o.baseline,
        progress=o.progress,
    )


def bench_soak(*, check: bool = False, **options: Any) -> dict[str, Any]:
    """`swarmsplit bench --soak`: a long realtime run of `robots` processes, each process's memory sampled."""
    o = make(BenchSoakOptions, options, where="bench_soak")
    load_preset(str(o.preset))  # a preset that is no preset refused before anything is measured
    if check:
        return {}
    from swarmsplit.tools.bench.soak import soak

    return soak(robots=o.robots, minutes=o.minutes, preset=o.preset, progress=o.progress)


def bench_scale(*, check: bool = False, **options: Any) -> dict[str, Any]:
    """`swarmsplit bench --scale`: one in-process run at each N (each in its own interpreter): ticks/s, x real time,
    the cost of a robot-tick and the peak RSS."""
    o = make(BenchScaleOptions, options, where="bench_scale")
    load_preset(str(o.preset))  # a preset that is no preset refused before anything is measured
    if check:
        return {}
    from swarmsplit.tools.bench.scale import scale_bench

    return scale_bench(robots=list(o.robots), seconds=o.seconds, preset=o.preset, python=o.python, progress=o.progress)


def bench_recording(*, check: bool = False, **options: Any) -> dict[str, Any]:
    """`swarmsplit bench --recording`: in-process runs with and without the recording at each N, the
    recording's size, and (`viewer`) the web viewer's load and click times on the last one."""
    o = make(BenchRecordingOptions, options, where="bench_recording")
    load_preset(str(o.preset))  # a preset that is no preset refused before anything is measured
    if o.keep is not None:
        output_dir(o.keep, flag="--keep", create=False)
    if check:
        return {}
    from swarmsplit.tools.bench.recording import recording_bench

    return recording_bench(
        robots=list(o.robots),
        seconds=o.seconds,
        repeats=o.repeats,
        preset=o.preset,
        robot_view=o.robot_view,
        viewer=o.viewer,
        keep=o.keep,
        progress=o.progress,
    )


def bench_viewer(recordings: Sequence[str | Path], *, check: bool = False) -> dict[str, Any]:
    """`swarmsplit bench --viewer-load`: the web viewer's load and click times on recordings already made."""
    if not recordings:
        raise ConfigError("--viewer-load: give at least one recording (a run's run.rrd)")
    missing = [p for p in recordings if not Path(p).is_file()]
    if missing:
        raise ConfigError(f"--viewer-load {missing[0]}: no such recording")
    if check:
        return {}
    from swarmsplit.tools.bench.recording import viewer_bench

    return viewer_bench([Path(p) for p in recordings])


def view(dirs: Sequence[str | Path], *, check: bool = False, **options: Any) -> int:
    """`swarmsplit view`: open the rerun viewer (a native window, or `web` on 127.0.0.1:port) on a run, or on
    several side by side, with the default layout or a saved `blueprint` (.rbl), and wait for it to close; its
    exit status. What the recording lacks (a run cut short, a file cut short) is said on stderr first."""
    import os
    import signal
    import subprocess
    import sys
    import tempfile

    from swarmsplit.runtime.processes import stop
    from swarmsplit.tools.review.viewer import viewer_command, viewing

    o = make(ViewOptions, options, where="view")
    web, port, blueprint = o.web, o.port, o.blueprint
    if blueprint is not None and not blueprint.is_file():
        raise ConfigError(f"--blueprint {blueprint}: no such file (a .rbl saved from the viewer: docs/recording.md)")
    with tempfile.TemporaryDirectory(prefix="swarmsplit-view-") as tmp:
        v = viewing(_paths_arg(dirs, "dirs"), Path(tmp), blueprint=blueprint)
        if not web and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            raise ConfigError(
                "no display for the viewer's window (DISPLAY is not set): --web serves the web viewer "
                "on 127.0.0.1 for a browser instead"
            )
        for w in v.warnings:
            print(f"swarmsplit view: warning: {w}", file=sys.stderr)
        if check:
            return 0
        if web:
            print(f"open http://127.0.0.1:{port}/ (Ctrl-C to stop)", file=sys.stderr)
        proc = subprocess.Popen(viewer_command(v, web=web, port=port), start_new_session=True)
        # the viewer (and the web viewer's server) is this command's: Ctrl-C or SIGTERM here stops it too
        old = signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt()))
        try:
            return proc.wait()
        except KeyboardInterrupt:
            stop([proc], term_s=5.0, kill_s=2.0)
            raise
        finally:
            signal.signal(signal.SIGTERM, old)
            if proc.poll() is None:
                stop([proc], term_s=5.0, kill_s=2.0)


def screenshot(dirs: Sequence[str | Path], png: str | Path, *, check: bool = False) -> bool:
    """`swarmsplit view --screenshot`: the web viewer on loopback at the run's end, screenshot into `png` by
    headless Chromium; whether the paper's three panels were all drawn."""
    import tempfile

    from swarmsplit.tools.review.viewer import screenshot_runs, viewing

    png = _path_arg(png, "png")
    if png.suffix.lower() != ".png":
        raise ConfigError(f"--screenshot {png}: expected a .png file")
    output_dir(png.parent if str(png.parent) else Path("."), flag="--screenshot", create=False)
    with tempfile.TemporaryDirectory(prefix="swarmsplit-view-") as tmp:
        v = viewing(_paths_arg(dirs, "dirs"), Path(tmp))
        return True if check else screenshot_runs(v, png, Path(tmp))


def figures(run_dir: str | Path) -> list[Path]:
    """The paper's Fig. 4-6 of a finished run, and its polarization, as PNG files in its directory."""
    from swarmsplit.tools.review.figures import make_figures

    d = _path_arg(run_dir, "run_dir")
    if not (d / "trajectory.npz").is_file():
        raise ConfigError(
            f"{d}: no trajectory.npz: figures need a run's directory as `swarmsplit run` writes it "
            "(a sweep keeps trajectories only with record=True)"
        )
    return make_figures(d)


# help() and an editor see every keyword of the functions that take an options class as **keywords
run.__signature__ = signature_of(RunOptions)  # type: ignore[attr-defined]
plan_run.__signature__ = signature_of(RunOptions)  # type: ignore[attr-defined]
check_run.__signature__ = signature_of(RunOptions)  # type: ignore[attr-defined]
reproduce.__signature__ = signature_of(ReproduceOptions, check=False)  # type: ignore[attr-defined]
explain.__signature__ = signature_of(ExplainOptions, check=False)  # type: ignore[attr-defined]
sweep.__signature__ = signature_of(SweepOptions, check=False)  # type: ignore[attr-defined]
ablate.__signature__ = signature_of(AblateOptions, check=False)  # type: ignore[attr-defined]
optimize.__signature__ = signature_of(OptimizeOptions, check=False)  # type: ignore[attr-defined]
results.__signature__ = signature_of(ResultsOptions, check=False)  # type: ignore[attr-defined]
bench.__signature__ = signature_of(BenchOptions, check=False)  # type: ignore[attr-defined]
bench_study.__signature__ = signature_of(BenchStudyOptions, check=False)  # type: ignore[attr-defined]
bench_soak.__signature__ = signature_of(BenchSoakOptions, check=False)  # type: ignore[attr-defined]
bench_scale.__signature__ = signature_of(BenchScaleOptions, check=False)  # type: ignore[attr-defined]
bench_recording.__signature__ = signature_of(BenchRecordingOptions, check=False)  # type: ignore[attr-defined]
view.__signature__ = signature_of(ViewOptions, check=False).replace(  # type: ignore[attr-defined]
    parameters=[
        inspect.Parameter("dirs", inspect.Parameter.POSITIONAL_OR_KEYWORD, annotation="Sequence[str | Path]"),
        *signature_of(ViewOptions, check=False).parameters.values(),
    ]
)
