"""`swarmsplit optimize`: search preset (or scenario) fields for the highest split rate, with Optuna.

Each trial is one set of values for the searched fields, run on the seeds of the search set under every
condition (in parallel, as a sweep runs its cells, and kept on disk in OUT/cells like a sweep's). Its score is
the 95 % Wilson lower bound of its split rate over all those runs (a rate measured on few runs counts for less),
trials with as many splits told apart by how near their runs come to splitting (`score`).
With --stages the seeds come in stages (e.g. 10, 30, then all): after each, a trial whose 99 % Wilson upper
bound is below the best score so far cannot beat the best and is pruned; only promising trials pay for every
seed. The study lives in OUT/study.db (Optuna's SQLite storage) and OUT/trials.csv (every finished or pruned
trial, rewritten after each): running the same command again resumes it, from study.db or, on a machine that
has only the committed trials.csv, from that; a trial cut short runs again and cells already run are not
rerun. Other --stages may resume it (they change how soon a hopeless trial stops, not a complete trial's
score); study.json's stage_history says from which trial each applied. At the end the best trial and the
base preset are run on held-out seeds the search never saw, and OUT/report.md, OUT/report.json and
OUT/best.toml (a preset: the base plus the best values) are written.

    swarmsplit optimize --out studies/opt --preset announced --scenario real_board --seeds 20 --trials 40 \\
        --param controller.weights.alpha=float:1:12 --param controller.perception.track_headings=bool \\
        --param controller.pairing.relative_window_ticks=int:2:8 --param controller.pairing.c_star=float:0.3:3:log
"""

from __future__ import annotations

import csv
import itertools
import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from swarmsplit.agents.config import CONTROLLER_PREFIX
from swarmsplit.agents.interface import DEFAULT_CONTROLLER, controller_spec
from swarmsplit.runtime.options import defaults_of
from swarmsplit.runtime.progress import progress
from swarmsplit.runtime.typed_toml import ConfigError, output_dir, parse_value, read_toml, to_toml
from swarmsplit.tools.options import OptimizeOptions
from swarmsplit.tools.studies.sweep import Cell, CellRunner, SweepRequest, _done, cells_of, validate, wilson
from swarmsplit.world.metrics import HEADLINE
from swarmsplit.world.summary import RunSummary

KINDS = ("float", "int", "choice", "bool")
INSTALL = 'pip install -e ".[optimize]"'


@dataclass(frozen=True, slots=True)
class Param:
    """One searched field: `key` as --set takes it (controller.x.y for a preset field), and its range."""

    key: str
    kind: str
    low: float | None = None
    high: float | None = None
    log: bool = False
    choices: tuple[Any, ...] = ()

    def ends(self) -> tuple[Any, Any]:
        """The two ends of the range (the first and last choice)."""
        if self.kind == "float":
            return self.low, self.high
        if self.kind == "int":
            return int(self.low), int(self.high)
        if self.kind == "bool":
            return False, True
        return self.choices[0], self.choices[-1]

    def distribution(self) -> Any:
        """Optuna's distribution of this field, as `suggest` samples it."""
        import optuna

        d = optuna.distributions
        if self.kind == "float":
            return d.FloatDistribution(self.low, self.high, log=self.log)
        if self.kind == "int":
            return d.IntDistribution(int(self.low), int(self.high), log=self.log)
        return d.CategoricalDistribution([False, True] if self.kind == "bool" else list(self.choices))

    def suggest(self, trial: Any) -> Any:
        if self.kind == "float":
            return trial.suggest_float(self.key, self.low, self.high, log=self.log)
        if self.kind == "int":
            return trial.suggest_int(self.key, int(self.low), int(self.high), log=self.log)
        if self.kind == "bool":
            return trial.suggest_categorical(self.key, [False, True])
        return trial.suggest_categorical(self.key, list(self.choices))


def parse_param(text: str) -> Param:
    """`KEY=float:LO:HI[:log]`, `KEY=int:LO:HI[:log]`, `KEY=choice:A,B,...` or `KEY=bool`."""
    key, sep, spec = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ConfigError(f"--param {text!r}: expected KEY=float:LO:HI, int:LO:HI, choice:A,B or bool")
    kind, _, rest = spec.strip().partition(":")
    if kind == "bool":
        return _checked(Param(key, "bool"), text)
    if kind == "choice":
        values = [parse_value(v.strip()) for v in rest.split(",") if v.strip()]
        return _checked(Param(key, "choice", choices=tuple(values)), text)
    if kind in ("float", "int"):
        parts = rest.split(":")
        if len(parts) not in (2, 3) or (len(parts) == 3 and parts[2] != "log"):
            raise ConfigError(f"--param {text!r}: expected {kind}:LO:HI or {kind}:LO:HI:log")
        try:
            low, high = float(parts[0]), float(parts[1])
        except ValueError:
            raise ConfigError(f"--param {text!r}: LO and HI must be numbers") from None
        return _checked(Param(key, kind, low, high, log=len(parts) == 3), text)
    raise ConfigError(f"--param {text!r}: the kind {kind!r} is not one of {list(KINDS)}")


def params_from_toml(path: str) -> list[Param]:
    """A [params] table: one sub-table per field, e.g. `"controller.weights.alpha" = {kind = "float", low = 1,
    high = 12, log = true}`; `choices = [...]` for a choice."""
    try:
        data = read_toml(path)
    except ConfigError as exc:
        raise ConfigError(f"--params {exc}") from None
    table = data.get("params")
    if not isinstance(table, dict) or not table or set(data) - {"params"}:
        raise ConfigError(f"{path}: expected one [params] table of fields to search, and nothing else")
    out = []
    for key, spec in table.items():
        if not isinstance(spec, dict) or spec.get("kind") not in KINDS:
            raise ConfigError(f"{path}: params.{key}: expected a table with kind one of {list(KINDS)}")
        unknown = set(spec) - {"kind", "low", "high", "log", "choices"}
        if unknown:
            raise ConfigError(f"{path}: params.{key}: unknown field(s) {sorted(unknown)}")
        try:
            p = Param(
                key,
                spec["kind"],
                spec.get("low"),
                spec.get("high"),
                bool(spec.get("log", False)),
                tuple(spec.get("choices", ())),
            )
        except TypeError:
            raise ConfigError(f"{path}: params.{key}: choices must be a list") from None
        out.append(_checked(p, f"{path}: params.{key}"))
    return out


def _checked(p: Param, where: str) -> Param:
    if p.kind in ("float", "int"):
        if not all(isinstance(v, int | float) and math.isfinite(v) for v in (p.low, p.high)):
            raise ConfigError(f"{where}: low and high must be finite numbers")
        if not p.low < p.high:
            raise ConfigError(f"{where}: low must be below high")
        if p.log and p.low <= 0:
            raise ConfigError(f"{where}: a log range needs low > 0")
    if p.kind == "choice" and len(p.choices) < 2:
        raise ConfigError(f"{where}: a choice needs at least two values")
    return p


@dataclass(frozen=True, slots=True)
class Condition:
    """One condition every trial runs under: a scenario and fields held in it (`--condition NAME:KEY=VALUE,...`).
    A study of several conditions scores a trial by its splits over all of them: a preset robust to each."""

    name: str
    scenario: str | None = None
    fixed: dict[str, Any] = field(default_factory=dict)


def parse_condition(text: str) -> Condition:
    """`NAME:[scenario=S,]KEY=VALUE,...`, e.g. `lossy:channel.loss=0.3` or `board:scenario=real_board`."""
    name, sep, rest = text.partition(":")
    if not sep or not name.strip():
        raise ConfigError(
            f"--condition {text!r}: expected NAME:[scenario=S,]KEY=VALUE,..., e.g. lossy:channel.loss=0.3"
        )
    fixed: dict[str, Any] = {}
    for item in filter(None, (x.strip() for x in rest.split(","))):
        key, eq, value = item.partition("=")
        if not eq or not key.strip():
            raise ConfigError(f"--condition {text!r}: {item!r} is not KEY=VALUE")
        fixed[key.strip()] = value.strip() if key.strip() == "scenario" else parse_value(value.strip())
    scenario = fixed.pop("scenario", None)
    return Condition(name.strip(), scenario, fixed)


OPT = defaults_of(OptimizeOptions)  # the defaults, OptimizeOptions' (tools/options.py)


@dataclass(slots=True)
class StudyRequest:
    out: Path
    params: list[Param]
    preset: str = OPT["preset"]
    scenario: str | None = OPT["scenario"]
    controller: str = OPT["controller"]
    fixed: dict[str, Any] = field(default_factory=dict)
    seeds: int = OPT["seeds"]
    seed_start: int = OPT["seed_start"]
    holdout: int = OPT["holdout"]
    holdout_start: int = OPT["holdout_start"]
    trials: int = OPT["trials"]
    jobs: int = 2
    sampler: str = OPT["sampler"]
    progress: bool = OPT["progress"]
    conditions: list[Condition] = field(default_factory=list)  # none: the one of --scenario and --fix
    stages: list[int] = field(default_factory=list)  # seeds after which a trial may be pruned (empty: none)
    starts: list[str] = field(default_factory=list)  # presets whose searched values are trials run first

    def __post_init__(self) -> None:
        self.controller = controller_spec(self.controller)  # one name each: a short or an older one is the same

    def setup(self) -> dict[str, Any]:
        """What makes two studies the same study (resuming another is refused)."""
        setup = {
            "params": [asdict(p) for p in self.params],
            "preset": self.preset,
            "scenario": self.scenario,
            "controller": self.controller,
            "fixed": self.fixed,
            "seeds": self.seeds,
            "seed_start": self.seed_start,
        }
        if self.conditions:  # (a study of one condition keeps the setup it had before conditions existed)
            setup["conditions"] = [asdict(c) for c in self.conditions]
        if self.stages:
            setup["stages"] = list(self.stages)
        return setup

    def seed_stages(self) -> list[int]:
        """The number of seeds a trial has run after each stage; the last is every seed."""
        return sorted({s for s in self.stages if 0 < s < self.seeds} | {self.seeds})

    def each_condition(self) -> list[Condition]:
        """The conditions a trial runs under: the given ones on top of --scenario and --fix, or just those."""
        if not self.conditions:
            return [Condition("", self.scenario, self.fixed)]
        return [Condition(c.name, c.scenario or self.scenario, self.fixed | c.fixed) for c in self.conditions]


def _sweep_of(
    req: StudyRequest, values: dict[str, Any], seeds: int, seed_start: int, cond: Condition | None = None
) -> SweepRequest:
    """The cells of one set of values under one condition, as a sweep of one combination."""
    cond = cond or req.each_condition()[0]
    return SweepRequest(
        out=req.out,
        grid={k: [v] for k, v in values.items()},
        seeds=seeds,
        seed_start=seed_start,
        jobs=req.jobs,
        preset=req.preset,
        scenario=cond.scenario,
        fixed=cond.fixed,
        transport="inproc",
        progress=False,
        controller=req.controller,
    )


def evaluate(runner: CellRunner, sweep_req: SweepRequest) -> list[RunSummary]:
    """The summaries of every cell of this combination, running the ones not yet on disk."""
    cells: list[Cell] = cells_of(sweep_req)
    runner.run(sweep_req, [c for c in cells if _done(sweep_req, c) is None])
    return [s for c in cells if (s := _done(sweep_req, c)) is not None]


def evaluate_all(
    runner: CellRunner, req: StudyRequest, values: dict[str, Any], seeds: int, seed_start: int
) -> dict[str, list[RunSummary]]:
    """The summaries of one set of values under every condition, by condition name (its cells run together,
    so that the workers stay busy across conditions)."""
    sweeps = {c.name: _sweep_of(req, values, seeds, seed_start, c) for c in req.each_condition()}
    runner.run_many([(sw, c) for sw in sweeps.values() for c in cells_of(sw) if _done(sw, c) is None])
    return {name: [s for c in cells_of(sw) if (s := _done(sw, c)) is not None] for name, sw in sweeps.items()}


def partial_credit(summaries: list[RunSummary]) -> float:
    """The mean share of the headline's checks (world/metrics.py: HEADLINE) that the runs pass: how near they come to
    splitting (an aligned flock that leaves a robot alone is nearer than one that never aligned)."""
    if not summaries:
        return 0.0
    passed = [sum(bool(s.split_checks.get(key)) for key in HEADLINE) / len(HEADLINE) for s in summaries]
    return math.fsum(passed) / len(passed)


def score(summaries: list[RunSummary], runs: int) -> tuple[float, int]:
    """The 95 % Wilson lower bound of the split rate over the runs (a run that failed counts as no split), and the
    number of splits. Trials with as many splits are told apart by their partial credit, weighted to stay below
    the step of one more split (half the bound of 1 split in `runs`): with no split yet, early in a search of the
    paper's own mechanisms, the sampler still learns which trials come nearer."""
    k = sum(bool(s.split) for s in summaries)
    return wilson(k, runs)[0] + 0.5 * wilson(1, runs)[0] * partial_credit(summaries), k


def check_study(req: StudyRequest) -> None:
    """Everything a study needs before it runs: Optuna, fields to search, a sampler, conditions with their own
    names, and every field loading at both ends of its range under every condition."""
    try:
        import optuna  # noqa: F401
    except ImportError:
        raise ConfigError(f"swarmsplit optimize needs Optuna: {INSTALL}") from None
    if not req.params:
        raise ConfigError("--param: give at least one field to search (or --params FILE.toml)")
    output_dir(req.out, create=False)
    if req.sampler not in ("tpe", "cmaes"):
        raise ConfigError(f"--sampler {req.sampler!r}: expected tpe or cmaes")
    names = [c.name for c in req.conditions]
    if len(set(names)) != len(names):
        raise ConfigError(f"--condition: the names must differ, got {names}")
    for start in req.starts:
        start_values(req, start)
    for cond in req.each_condition():
        for end in (0, -1):  # every field loads at both ends of its range under every condition, before any run
            validate(_sweep_of(req, {p.key: p.ends()[end] for p in req.params}, 1, 0, cond))


def optimize(req: StudyRequest) -> dict[str, Any]:
    """Run (or resume) the study; returns the report it writes."""
    check_study(req)
    import optuna

    output_dir(req.out)
    setup_file = req.out / "study.json"
    setup = json.loads(json.dumps(req.setup()))  # as it reads back from the file (tuples become lists)
    before = json.loads(setup_file.read_text()) if setup_file.exists() else None
    if before is not None and _what_is_searched(before) != _what_is_searched(setup):
        raise ConfigError(f"--out {req.out}: holds another study (see {setup_file}); choose another directory")

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    if req.sampler == "cmaes":
        try:
            sampler: Any = optuna.samplers.CmaEsSampler(seed=0, warn_independent_sampling=False)
        except ImportError:
            raise ConfigError("--sampler cmaes needs the cmaes package: pip install cmaes") from None
    else:
        sampler = optuna.samplers.TPESampler(seed=0, multivariate=True)
    fresh = not (req.out / "study.db").exists()
    study = optuna.create_study(
        storage=f"sqlite:///{req.out / 'study.db'}",
        study_name="swarmsplit",
        direction="maximize",
        sampler=sampler,
        load_if_exists=True,
    )
    if fresh and (req.out / "trials.csv").exists():
        restore_trials(study, req)  # a committed study on a machine without its database
    setup_file.write_text(
        json.dumps(with_stage_history(setup, before, len(study.get_trials(deepcopy=False))), indent=2) + "\n"
    )
    for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)):
        study.tell(t.number, state=optuna.trial.TrialState.FAIL)  # cut short: its values run again
        study.enqueue_trial(t.params, skip_if_exists=False)
    base = base_values(req)
    if base is not None:  # the base preset itself is a trial: the best so far from the start, so pruning has a bar
        study.enqueue_trial(base, skip_if_exists=True)
    for start in req.starts:  # points measured elsewhere, run once each (not again when the study resumes)
        study.enqueue_trial(start_values(req, start), skip_if_exists=True)
    finished = (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED)
    todo = max(0, req.trials - len(study.get_trials(deepcopy=False, states=finished)))
    bar = progress(total=req.trials, initial=req.trials - todo, unit="trial", desc="optimize", enabled=req.progress)
    runs_per_seed = len(req.each_condition())

    with CellRunner(req.jobs) as runner:

        def objective(trial: Any) -> float:
            values = {p.key: p.suggest(trial) for p in req.params}
            for seeds in req.seed_stages():
                by_cond = evaluate_all(runner, req, values, seeds, req.seed_start)
                summaries = [s for rows in by_cond.values() for s in rows]
                value, k = score(summaries, seeds * runs_per_seed)
                trial.set_user_attr("splits", k)
                trial.set_user_attr("runs", seeds * runs_per_seed)
                trial.set_user_attr("splits_by_condition", {n: score(r, seeds)[1] for n, r in by_cond.items()})
                trial.set_user_attr("mean_abs_omega_final", _mean_w(summaries))
                trial.report(k / (seeds * runs_per_seed), seeds)
                if seeds < req.seeds and cannot_beat(k, seeds * runs_per_seed, _best(study)):
                    raise optuna.TrialPruned()
            return value

        def after(study: Any, _trial: Any) -> None:
            write_trials(req, study)  # the table a search is audited and resumed by, after every trial
            bar.update(1)
            bar.set_postfix_str(f"best {_best(study):.2f}")

        if todo:
            study.optimize(objective, n_trials=todo, callbacks=[after])
        bar.close()
        write_trials(req, study)
        best = study.best_trial
        held_best = evaluate_all(runner, req, best.params, req.holdout, req.holdout_start)
        held_base = evaluate_all(runner, req, {}, req.holdout, req.holdout_start)
    return write_report(req, study, held_best, held_base)


def _what_is_searched(setup: dict[str, Any]) -> dict[str, Any]:
    """A study's identity: its setup but for its pruning stages, which say how soon a hopeless trial stops, not
    what a trial scores (a complete trial runs every seed whatever the stages); its controller by the one name."""
    out = {k: v for k, v in setup.items() if k not in ("stages", "stage_history")}
    out["controller"] = controller_spec(out.get("controller", DEFAULT_CONTROLLER))
    return out


def with_stage_history(setup: dict[str, Any], before: dict[str, Any] | None, next_trial: int) -> dict[str, Any]:
    """The setup to write to study.json, with `stage_history`: the stages each run of the study pruned by and the
    first trial number each applied to, so that a table whose pruned trials stopped at different seeds says why."""
    history = list(
        (before or {}).get("stage_history")
        or ([{"from_trial": 0, "stages": before.get("stages", [])}] if before else [])
    )
    stages = setup.get("stages", [])
    if not history or history[-1]["stages"] != stages:
        history.append({"from_trial": next_trial if history else 0, "stages": stages})
    return {**setup, "stage_history": history}


def _history(req: StudyRequest) -> list[dict[str, Any]]:
    return json.loads((req.out / "study.json").read_text()).get("stage_history", [])


def _stages_text(req: StudyRequest) -> str:
    """The stages as the report says them: "10, 30 seeds", or if they changed during the study
    "10, 30 (trials 0-56); 10, 30, 60 (from trial 57) seeds"."""

    def seeds(stages: list[int]) -> str:
        return ", ".join(str(s) for s in sorted(stages) if 0 < s < req.seeds)

    history = _history(req)
    if len(history) < 2:
        return f"{seeds(req.stages)} seeds"
    parts = [
        f"{seeds(h['stages']) or 'none'} (trials {h['from_trial']}-{nxt['from_trial'] - 1})"
        for h, nxt in itertools.pairwise(history)
    ]
    return (
        "; ".join([*parts, f"{seeds(history[-1]['stages']) or 'none'} (from trial {history[-1]['from_trial']})"])
        + " seeds"
    )


def base_values(req: StudyRequest) -> dict[str, Any] | None:
    """The searched fields' values in the base preset (and scenario), or None when one lies outside its range."""
    values, outside = _values_in(req, req.preset)
    return None if outside else values


def start_values(req: StudyRequest, preset: str) -> dict[str, Any]:
    """The searched fields' values in a --start preset; ConfigError naming a field outside its range."""
    values, outside = _values_in(req, preset)
    if outside:
        raise ConfigError(f"--start {preset}: {outside} = {values.get(outside)!r} lies outside its searched range")
    return values


def _values_in(req: StudyRequest, preset: str) -> tuple[dict[str, Any], str]:
    """Each searched field's value in the preset (and the scenario), and the first that lies outside its range."""
    from swarmsplit.agents.config import load_preset
    from swarmsplit.runtime.typed_toml import to_dict
    from swarmsplit.world.scenario import load_scenario

    tables = {"controller": to_dict(load_preset(preset)), **to_dict(load_scenario(req.scenario))}
    out: dict[str, Any] = {}
    for p in req.params:
        node: Any = tables
        for part in p.key.split("."):
            node = node.get(part) if isinstance(node, dict) else None
        out[p.key] = node
        inside = (
            (p.kind in ("float", "int") and isinstance(node, int | float) and p.low <= node <= p.high)
            or (p.kind == "bool" and isinstance(node, bool))
            or (p.kind == "choice" and node in p.choices)
        )
        if not inside:
            return out, p.key
    return out, ""


PRUNE_Z = 2.5758  # a trial is pruned when even its 99 % Wilson upper bound is below the best score


def cannot_beat(splits: int, runs: int, best_score: float) -> bool:
    """After `runs` of a trial's runs: is its split rate, at 99 % confidence, below the best score so far (the
    best trial's 95 % Wilson lower bound)? Then it cannot beat the best and need not run more seeds."""
    return best_score > 0.0 and wilson(splits, runs, z=PRUNE_Z)[1] < best_score


def _best(study: Any) -> float:
    try:
        return float(study.best_value)
    except ValueError:  # no trial complete yet
        return 0.0


def _mean_w(summaries: list[RunSummary]) -> float | None:
    w = [s.mean_abs_omega_final for s in summaries]
    return sum(w) / len(w) if w else None


def write_report(
    req: StudyRequest, study: Any, held_best: dict[str, list[RunSummary]], held_base: dict[str, list[RunSummary]]
) -> dict[str, Any]:
    """OUT/report.md, OUT/report.json and OUT/best.toml; `held_*` are the held-out summaries by condition."""
    import optuna

    trials = [t for t in study.get_trials(deepcopy=False) if t.state == optuna.trial.TrialState.COMPLETE]
    trials.sort(key=lambda t: (-t.value, t.number))
    pruned = len(study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.PRUNED,)))
    best = study.best_trial
    conds = req.each_condition()
    runs = req.seeds * len(conds)

    def held(rows: list[RunSummary]) -> dict[str, Any]:
        k = sum(bool(s.split) for s in rows)
        return {"splits": k, "runs": len(rows), "wilson95": wilson(k, len(rows))}

    pooled = {name: held([s for r in h.values() for s in r]) for name, h in (("best", held_best), ("base", held_base))}
    report = {
        "best_trial": best.number,
        "best_params": best.params,
        "search_score": best.value,
        "search_splits": best.user_attrs.get("splits"),
        "search_runs": runs,
        "search_seeds": [req.seed_start, req.seed_start + req.seeds - 1],
        "holdout_seeds": [req.holdout_start, req.holdout_start + req.holdout - 1],
        "holdout_best": pooled["best"],
        "holdout_base": pooled["base"],
        "trials": len(trials) + pruned,
        "complete": len(trials),
        "pruned": pruned,
        "stages": req.seed_stages(),
        "stage_history": _history(req),
        "conditions": [
            {
                "name": c.name,
                "scenario": c.scenario,
                "fixed": c.fixed,
                "holdout_best": held(held_best[c.name]),
                "holdout_base": held(held_base[c.name]),
            }
            for c in conds
        ]
        if req.conditions
        else [],
    }
    (req.out / "best.toml").write_text(best_preset(req.preset, best.params))

    def rate(h: dict[str, Any]) -> str:
        lo, hi = h["wilson95"]
        return f"{h['splits']}/{h['runs']} = {h['splits'] / max(1, h['runs']):.0%} [{lo:.2f}, {hi:.2f}]"

    where = (
        f"under {len(conds)} conditions ({', '.join(c.name for c in conds)}), pooled"
        if req.conditions
        else f"scenario {req.scenario or 'paper'}"
    )
    lines = [
        f"# Study: preset {req.preset}, {where}",
        "",
        (
            f"{len(trials) + pruned} trials ({pruned} pruned after a stage of {_stages_text(req)}), "
            if pruned
            else f"{len(trials)} trials, "
        )
        + "each scored by the 95 % Wilson lower bound of its split rate over seeds "
        f"{req.seed_start}-{req.seed_start + req.seeds - 1}"
        + (" under every condition" if req.conditions else "")
        + f"; the best and the base preset then on held-out seeds "
        f"{req.holdout_start}-{req.holdout_start + req.holdout - 1}.",
        "",
        "| | values | search seeds | held-out seeds |",
        "|---|---|---|---|",
        f"| best (trial {best.number}) | {_fmt(best.params)} | {best.user_attrs.get('splits')}/{runs} "
        f"(score {best.value:.2f}) | {rate(report['holdout_best'])} |",
        f"| base preset | as in {req.preset} | | {rate(report['holdout_base'])} |",
        "",
    ]
    if req.conditions:
        lines += [
            "Held out, by condition:",
            "",
            "| condition | scenario | fields | best | base |",
            "|---|---|---|---|---|",
        ]
        lines += [
            f"| {c['name']} | {c['scenario'] or 'paper'} | {_fmt(c['fixed'])} | {rate(c['holdout_best'])} | "
            f"{rate(c['holdout_base'])} |"
            for c in report["conditions"]
        ]
        lines.append("")
    lines += [
        "Top trials:",
        "",
        "| trial | values | splits | score |",
        "|---|---|---|---|",
        *[
            f"| {t.number} | {_fmt(t.params)} | {t.user_attrs.get('splits')}/{runs} | {t.value:.2f} |"
            for t in trials[:10]
        ],
        "",
        f"`--preset {req.out / 'best.toml'}` runs the best values.",
        "",
        "![The search's history](history.png)",
        "",
        "![What each field is worth](importance.png)",
        "",
        f'`optuna-dashboard sqlite:///{req.out / "study.db"}` browses the study (pip install -e ".[dashboard]").',
    ]
    plot_history(study, req.out / "history.png")
    importance = plot_importance(study, req.out / "importance.png")
    report["importance"] = importance
    (req.out / "report.md").write_text("\n".join(lines) + "\n")
    (req.out / "report.json").write_text(json.dumps(report, indent=2) + "\n")
    return report


def plot_history(study: Any, path: Path) -> None:
    """The search's history: each trial's score (a pruned trial at its split rate when it stopped) and the best so
    far."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import optuna

    states = (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED)
    trials = study.get_trials(deepcopy=False, states=states)
    fig, ax = plt.subplots(figsize=(7, 3.5), dpi=120)
    done = [t for t in trials if t.state == optuna.trial.TrialState.COMPLETE]
    cut = [t for t in trials if t.state == optuna.trial.TrialState.PRUNED]
    ax.plot([t.number for t in done], [t.value for t in done], "o", ms=3, color="#1f77b4", label="complete: its score")
    ax.plot(
        [t.number for t in cut],
        [max(t.intermediate_values.values(), default=0.0) for t in cut],
        "x",
        ms=3,
        color="#999999",
        label="pruned: its split rate when stopped",
    )
    best, line = -math.inf, []
    for t in sorted(done, key=lambda t: t.number):
        best = max(best, t.value)
        line.append((t.number, best))
    if line:
        ax.step(*zip(*line, strict=True), where="post", color="#d62728", label="the best so far")
    ax.set_xlabel("trial")
    ax.set_ylabel("score (95 % Wilson lower bound)")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def plot_importance(study: Any, path: Path) -> dict[str, float]:
    """What each searched field is worth to the score, by Optuna's PED-ANOVA over the complete trials (how much
    the field's distribution in the best trials differs from all of them; no random forest, so the same study gives
    the same bars); the importances, or {} when too few trials are complete."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import optuna

    complete = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
    if len(complete) < 2 or len({t.value for t in complete}) < 2:
        return {}
    evaluator = optuna.importance.PedAnovaImportanceEvaluator()
    imp = optuna.importance.get_param_importances(study, evaluator=evaluator)
    names = [k.removeprefix(CONTROLLER_PREFIX) for k in imp][::-1]
    fig, ax = plt.subplots(figsize=(7, 0.3 * len(imp) + 1.2), dpi=120)
    ax.barh(names, list(imp.values())[::-1], color="#1f77b4")
    ax.set_xlabel("importance to the score (PED-ANOVA)")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return {k: float(v) for k, v in imp.items()}


TRIAL_COLUMNS = ("trial", "state", "splits", "runs", "score", "mean_abs_omega_final")  # beside the values and splits:*


def write_trials(req: StudyRequest, study: Any) -> None:
    """OUT/trials.csv: every finished trial (complete or pruned) in the order it was made, with its values, its
    splits and runs (a pruned trial's when it was stopped), per condition, and its score (complete ones)."""
    import optuna

    keys = [p.key for p in req.params]
    by = [f"splits:{c.name}" for c in req.conditions]
    states = (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED)
    tmp = req.out / "trials.csv.tmp"
    with tmp.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["trial", "state", *keys, "splits", "runs", *by, "score", "mean_abs_omega_final"])
        for t in study.get_trials(deepcopy=False, states=states):
            per = t.user_attrs.get("splits_by_condition", {})
            values = [json.dumps(t.params.get(k)) for k in keys]
            splits = [t.user_attrs.get("splits"), t.user_attrs.get("runs"), *(per.get(c.name) for c in req.conditions)]
            w.writerow(
                [
                    t.number,
                    t.state.name.lower(),
                    *values,
                    *splits,
                    "" if t.value is None else repr(t.value),
                    t.user_attrs.get("mean_abs_omega_final"),
                ]
            )
    tmp.replace(req.out / "trials.csv")


def read_trials(path: Path) -> list[dict[str, Any]]:
    """A trials.csv as `write_trials` writes it: each trial's number, state ("complete" or "pruned"), values by
    field, splits and runs, splits by condition, score (None for a pruned trial) and final mean abs(w)."""
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    out = []
    for r in rows:
        w = r["mean_abs_omega_final"]
        per = {k.removeprefix("splits:"): v for k, v in r.items() if k.startswith("splits:")}
        fields = [k for k in r if k not in TRIAL_COLUMNS and not k.startswith("splits:")]
        out.append(
            {
                "trial": int(r["trial"]),
                "state": r["state"],
                "values": {k: json.loads(r[k]) for k in fields},
                "splits": int(r["splits"]),
                "runs": int(r["runs"]),
                "by_condition": {c: int(v) for c, v in per.items() if v},
                "score": float(r["score"]) if r["state"] == "complete" and r["score"] else None,
                "mean_abs_omega_final": float(w) if w else None,
            }
        )
    return out


def restore_trials(study: Any, req: StudyRequest) -> None:
    """Put the trials of OUT/trials.csv into an empty study with their numbers: the committed table of a study is
    enough to audit it and to resume it elsewhere. A number missing from the table (a trial cut short, which
    ran again under the next number) stays taken by a failed trial, as in the study the table was written from."""
    import optuna

    dists = {p.key: p.distribution() for p in req.params}
    for t in read_trials(req.out / "trials.csv"):
        while len(study.trials) < t["trial"]:
            study.add_trial(optuna.trial.create_trial(state=optuna.trial.TrialState.FAIL))
        per = {c.name: t["by_condition"][c.name] for c in req.conditions if c.name in t["by_condition"]}
        attrs = {
            "splits": t["splits"],
            "runs": t["runs"],
            "splits_by_condition": per,
            "mean_abs_omega_final": t["mean_abs_omega_final"],
        }
        complete = t["state"] == "complete"
        study.add_trial(
            optuna.trial.create_trial(
                params={k: t["values"][k] for k in dists},
                distributions=dists,
                user_attrs=attrs,
                state=optuna.trial.TrialState.COMPLETE if complete else optuna.trial.TrialState.PRUNED,
                value=t["score"] if complete else None,
                intermediate_values={} if complete else {t["runs"]: t["splits"] / t["runs"]},
            )
        )


def _fmt(params: dict[str, Any]) -> str:
    return ", ".join(f"{k.removeprefix(CONTROLLER_PREFIX)} = {_round(v)}" for k, v in params.items()) or "-"


def _round(v: Any) -> Any:
    return float(f"{v:.4g}") if isinstance(v, float) else v


def best_preset(base: str, params: dict[str, Any]) -> str:
    """A preset file of the best trial: a named base preset and the controller fields it changes, or, from a
    preset file, every field (scenario fields searched are said in a comment)."""
    from swarmsplit.agents.config import PRESETS, load_preset, split_sets

    scen, ctl = split_sets(params)
    head = ["# The best trial of a `swarmsplit optimize` study (its report.md says on which seeds)."]
    head += [f"# searched scenario field, not a preset field: {k} = {v!r}" for k, v in scen.items()]
    if base in PRESETS:
        tables: dict[str, dict[str, Any]] = {}
        for key, value in ctl.items():
            table, _, name = key.rpartition(".")
            tables.setdefault(table, {})[name] = value
        return "\n".join(head) + "\n" + to_toml({"base": base, **tables})
    return "\n".join(head) + "\n" + to_toml(load_preset(base, ctl).to_dict())
