"""`swarmsplit sweep`: a grid over any scenario or preset field times seeds, in parallel, resumable.

Each cell (one combination of values, one seed) is one complete run whose `summary.json` is kept in
`OUT/cells/<cell>/`; a cell with a completed summary is never rerun, so an interrupted sweep picks up
where it stopped, unless its summary was made from another preset or scenario than the cell's now (a file
edited since): that run is made again rather than mixed into the results. `results.csv` has one row per
run (every varied field, the seed, every scalar summary metric); `aggregate.csv` and `aggregate.md` have one
row per combination with the split success rate and its 95 % Wilson interval.
"""

from __future__ import annotations

import csv
import functools
import hashlib
import itertools
import json
import math
import multiprocessing
import os
import signal
import statistics
import sys
import types
from collections.abc import Iterable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from swarmsplit.agents.config import split_sets, with_added_fields
from swarmsplit.agents.interface import DEFAULT_CONTROLLER, controller_name, controller_spec
from swarmsplit.runtime.options import defaults_of
from swarmsplit.runtime.progress import progress
from swarmsplit.runtime.typed_toml import ConfigError, output_dir
from swarmsplit.tools.options import SweepOptions
from swarmsplit.world.metrics import failure_counts, min_separation_deg
from swarmsplit.world.summary import RunSummary, read_summary


def wilson(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95 % by default; z = 2.5758 for 99 %)."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    # at 0 or n successes the bound is exactly 0 or 1; the floating-point sum lands an ulp inside it
    low = 0.0 if successes == 0 else max(0.0, centre - half)
    high = 1.0 if successes == n else min(1.0, centre + half)
    return (low, high)


@dataclass(frozen=True, slots=True)
class Cell:
    combo: tuple[tuple[str, Any], ...]
    seed: int
    context: str = ""  # preset, scenario and --fix values: a change makes new cells, never mixes results

    @property
    def combo_id(self) -> str:
        return hashlib.sha1(json.dumps([self.context, self.combo], sort_keys=True).encode()).hexdigest()[:10]

    @property
    def name(self) -> str:
        return cell_name(self.combo_id, self.seed)

    def tag(self) -> dict[str, Any]:
        """What a run's summary says of the cell it is."""
        return {"combo": dict(self.combo), "seed": self.seed, "combo_id": self.combo_id}


def cell_name(combo_id: Any, seed: Any) -> str:
    """A cell's name, `combo_id-sSEED`: its directory under cells/, and how a results.csv row names its cell."""
    return f"{combo_id}-s{seed}"


def row_cell(row: dict[str, Any]) -> str:
    """The name of the cell a results.csv row is of."""
    return cell_name(row.get("combo_id"), row.get("seed"))


SWEEP = defaults_of(SweepOptions)  # the defaults, SweepOptions' (tools/options.py)


@dataclass(slots=True)
class SweepRequest:
    out: Path
    grid: dict[str, list[Any]]
    seeds: int = SWEEP["seeds"]
    seed_start: int = SWEEP["seed_start"]
    jobs: int = 2
    preset: str = SWEEP["preset"]
    scenario: str | None = None
    fixed: dict[str, Any] = field(default_factory=dict)  # --fix key=value applied to every cell
    transport: str = SWEEP["transport"]
    record: bool = SWEEP["record"]
    progress: bool = SWEEP["progress"]
    controller: str = SWEEP["controller"]
    dask: str | None = None  # the address of a Dask scheduler to run the cells on, instead of local workers
    conditions: dict[str, dict[str, Any]] = field(default_factory=dict)  # `condition` values: named sets of fields

    def __post_init__(self) -> None:
        self.controller = controller_spec(self.controller)  # one name each: a short or an older one is the same
        if self.conditions and CONDITION not in self.grid:
            self.grid = {CONDITION: list(self.conditions), **self.grid}  # the conditions are an axis of the grid
        unknown = [c for c in self.grid.get(CONDITION, []) if c not in self.conditions]
        if unknown:
            raise ConfigError(f"grid condition: {unknown[0]!r} is not one of the conditions {sorted(self.conditions)}")


def cells_of(req: SweepRequest) -> list[Cell]:
    keys = list(req.grid)
    combos = [tuple(zip(keys, vals, strict=True)) for vals in itertools.product(*(req.grid[k] for k in keys))]
    # the controller joins the context only when it is not the default: cells of earlier sweeps keep their ids
    ctx = {"preset": req.preset, "scenario": req.scenario, "fixed": req.fixed, "transport": req.transport}
    if req.controller != DEFAULT_CONTROLLER:
        ctx["controller"] = req.controller
    if req.conditions:  # (what each condition sets is the cell's identity, as the fields it holds)
        ctx["conditions"] = req.conditions
    context = json.dumps(ctx, sort_keys=True)
    return [Cell(c, s, context) for c in combos for s in range(req.seed_start, req.seed_start + req.seeds)]


CONDITION = "condition"  # the grid key whose values name one of the sweep's conditions (a set of fields each)
RUN_KEYS = ("preset", "scenario", CONDITION)  # grid keys that choose the run rather than set one field


def _values(req: SweepRequest, cell: Cell) -> dict[str, Any]:
    """Every field a cell sets, by its key: the fixed ones, its condition's, its own combination's."""
    combo = dict(cell.combo)
    held = req.conditions.get(combo.get(CONDITION), {}) if CONDITION in combo else {}
    return {**req.fixed, **held, **combo}


def _run_choice(req: SweepRequest, cell: Cell) -> tuple[str, str | None]:
    """The preset and scenario of a cell: the sweep's, or the cell's own where the grid or its condition varies
    them."""
    values = _values(req, cell)
    return str(values.get("preset", req.preset)), values.get("scenario", req.scenario)


def _overrides(req: SweepRequest, cell: Cell) -> tuple[dict[str, Any], dict[str, Any]]:
    values = {k: v for k, v in _values(req, cell).items() if k not in RUN_KEYS}
    scen, ctl = split_sets(values)
    scen["run.seed"] = cell.seed
    return scen, ctl


def cell_named(req: SweepRequest, name: str) -> Cell:
    """The cell of a sweep by its name (`combo_id-sSEED`, its directory under cells/ and its results.csv row);
    ConfigError when the sweep has no such cell."""
    for cell in cells_of(req):
        if cell.name == name:
            return cell
    raise ConfigError(f"{req.out}: {name} is no cell of its sweep.json (a cell is named COMBO_ID-sSEED)")


def cell_run(req: SweepRequest, cell: Cell) -> dict[str, Any]:
    """A cell's run as `swarmsplit.run` takes it (its preset, scenario, controller, and every field it sets, its
    seed among them): the run `run_cell` makes, made again anywhere from the sweep's sweep.json alone."""
    preset, scenario = _run_choice(req, cell)
    values = {k: v for k, v in _values(req, cell).items() if k not in RUN_KEYS}
    return {
        "preset": preset,
        "scenario": scenario,
        "controller": req.controller,
        "set": {**values, "run.seed": cell.seed},
    }


def validate(req: SweepRequest) -> None:
    """Load every combination's scenario and preset once, so a bad value fails before any run starts."""
    from swarmsplit.agents.interface import controller_factory
    from swarmsplit.world.scenario import load_scenario

    output_dir(req.out, create=False)
    seen = set()
    for cell in cells_of(req):
        if cell.combo_id in seen:
            continue
        seen.add(cell.combo_id)
        scen, ctl = _overrides(req, cell)
        preset, scenario = _run_choice(req, cell)
        load_scenario(scenario, scen)
        controller_factory(req.controller, preset, ctl)


def run_cell(
    req: SweepRequest, cell: Cell, out: Path | None = None, *, named: tuple[Cell, str] | None = None
) -> RunSummary:
    """One run in this (worker) process, its outputs in `out` (default: the cell's directory); its summary.
    `named`: the cell and its preset as the user named them, when `req` and `cell` point at local copies of
    their files (a Dask worker's)."""
    from swarmsplit.tools.experiment.launch import RunRequest, run
    from swarmsplit.world.scenario import load_scenario

    scen, ctl = _overrides(req, cell)
    preset, scenario = _run_choice(req, cell)
    result = run(
        RunRequest(
            scenario=load_scenario(scenario, scen),
            preset=preset,
            out=out or req.out / "cells" / cell.name,
            controller=req.controller,
            controller_overrides=ctl,
            record=req.record,
            transport=req.transport,
            progress=False,
            keep_trajectory=req.record,  # a 1000-run sweep keeps only what it reports
            sweep_cell=(named[0] if named else cell).tag(),
            preset_label=named[1] if named else None,
        )
    )
    return result.summary


def _finished(req: SweepRequest, cell: Cell) -> RunSummary | None:
    """The summary of a cell that has run to its end, whatever it was made from, or None."""
    try:
        s = read_summary(req.out / "cells" / cell.name)
    except (OSError, ValueError):
        return None
    return s if s.completed and s.sweep_cell else None


def _done(req: SweepRequest, cell: Cell) -> RunSummary | None:
    """The summary of a cell that has run to its end from the preset and scenario it would run now, or None.

    A cell is named by the preset and scenario as given (a name or a path), so a preset edited since a run
    would otherwise keep that run: its summary's resolved configuration must equal the cell's at this code."""
    s = _finished(req, cell)
    return s if s is not None and _made_as_now(req, cell, s) else None


def _made_as_now(req: SweepRequest, cell: Cell, s: RunSummary) -> bool:
    ctl_now, scen_now = _configs_now(req, cell)
    scen = {**s.scenario_config, "run": {k: v for k, v in s.scenario_config.get("run", {}).items() if k != "seed"}}
    return with_added_fields(s.controller_config) == ctl_now and scen == scen_now


def _configs_now(req: SweepRequest, cell: Cell) -> tuple[dict[str, Any], dict[str, Any]]:
    """The resolved controller and scenario configuration (its seed left out) a cell's run records, as JSON
    reads them back; cached by what they are made of, the files' contents included."""
    scen, ctl = _overrides(req, cell)
    scen.pop("run.seed")
    preset, scenario = _run_choice(req, cell)
    return _resolved(
        req.controller,
        preset,
        scenario,
        json.dumps(ctl, sort_keys=True),
        json.dumps(scen, sort_keys=True),
        _stamp(preset),
        _stamp(scenario),
        _packaged(),
    )


def _stamp(name: str | None) -> tuple[str, int, int] | None:
    """A preset or scenario file's identity and version (path, size, mtime); None for a packaged name."""
    if not name or not name.endswith(".toml"):
        return None
    try:
        st = Path(name).stat()
    except OSError:
        return None
    return (str(Path(name).resolve()), st.st_size, st.st_mtime_ns)


def _packaged() -> tuple[tuple[str, int, int], ...]:
    """The version of every packaged preset and scenario file: a named one, or the base a file starts from,
    edited while a long-lived process (a notebook's) sweeps, is then seen as a file given by its path is."""
    from importlib import resources

    files = [
        f
        for pkg, folder in (("swarmsplit.agents", "presets"), ("swarmsplit.world", "scenarios"))
        for f in resources.files(pkg).joinpath(folder).iterdir()
        if f.name.endswith(".toml")
    ]
    return tuple(sorted((str(f), (st := Path(str(f)).stat()).st_size, st.st_mtime_ns) for f in files))


@functools.lru_cache(maxsize=256)
def _resolved(
    controller: str, preset: str, scenario: str | None, ctl: str, scen: str, *_stamps: Any
) -> tuple[dict[str, Any], dict[str, Any]]:
    from swarmsplit.agents.interface import controller_factory
    from swarmsplit.runtime.typed_toml import to_dict
    from swarmsplit.world.scenario import load_scenario

    config = to_dict(controller_factory(controller, preset, json.loads(ctl)).config)
    scenario_config = to_dict(load_scenario(scenario, json.loads(scen)))
    scenario_config["run"].pop("seed")
    return json.loads(json.dumps(config)), json.loads(json.dumps(scenario_config))


SCALARS = (
    "split",
    "split_strict",
    "heading_separation_at_t_off_deg",
    "group_radius_m",
    "split_time_s",
    "polarization_at_stimulus",
    "final_polarization",
    "mean_abs_omega_final",
    "max_robot_abs_omega_final",
    "min_group_polarization_window",
    "min_heading_separation_window_deg",
    "stable_last_s",
    "collisions",
    "missed_commands",
    "rejected_messages",
    "ticks",
    "duration_s",
    "wall_s",
    "ticks_per_s",
    "flock_heading_at_t_on_deg",
    "stimulated_separation_m",
    "paired_before_t_on",
)


def row_of(summary: RunSummary, keys: list[str]) -> dict[str, Any]:
    """One results.csv row: the varied fields, the seed and every scalar metric."""
    cell = summary.sweep_cell or {}
    row: dict[str, Any] = {
        k: json.dumps(cell["combo"][k]) if isinstance(cell["combo"][k], list) else cell["combo"][k] for k in keys
    }
    row["seed"] = cell["seed"]
    row["combo_id"] = cell["combo_id"]
    for k in SCALARS:
        row[k] = getattr(summary, k)
    row["outcome"] = summary.outcome
    row["commit"] = run_commit(summary)
    row["final_groups"] = len(summary.final_groups)
    row["final_group_sizes"] = group_sizes(summary.final_groups)
    row["min_group_polarization"] = min(summary.final_group_polarization, default=None)
    # the last instant alone, as the criterion read it before it looked over the window (docs/reproduction.md)
    heads = summary.final_group_headings_deg
    row["final_heading_separation_deg"] = min_separation_deg(heads) if len(heads) >= 2 else None
    for k in ("recruits_before_t_on", "recruits_after_t_on", "recruits_at_t_off"):  # per stimulated robot: "4-6"
        v = getattr(summary, k)
        row[k] = "-".join(map(str, v)) if v else None
    for k, v in summary.comms.items():
        row[f"comms_{k}"] = v
    for k, v in summary.split_checks.items():
        row[f"check_{k}"] = v
    return row


def group_sizes(groups: list[list[int]]) -> str:
    """Groups as results.csv's final_group_sizes holds them: their sizes, largest first ("14-6")."""
    return "-".join(str(len(g)) for g in sorted(groups, key=len, reverse=True))


def run_commit(summary: RunSummary) -> str:
    """The commit a run was made at (short; "+dirty" with changes not committed; "" outside a checkout)."""
    head = summary.provenance.get("commit") or ""
    return head[:7] + ("+dirty" if head and summary.provenance.get("dirty") else "")


def aggregate(rows: list[dict[str, Any]], keys: list[str]) -> list[dict[str, Any]]:
    groups: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(r["combo_id"], []).append(r)
    out = []
    for rs in groups.values():
        n = len(rs)
        k = sum(bool(r["split"]) for r in rs)
        lo, hi = wilson(k, n)
        times = [r["split_time_s"] for r in rs if r["split"] and r["split_time_s"] is not None]
        agg = {key: rs[0][key] for key in keys}
        agg.update(
            runs=n,
            splits=k,
            split_rate=k / n,
            ci95_low=lo,
            ci95_high=hi,
            splits_strict=sum(_true(r.get("split_strict")) for r in rs),
            median_split_time_s=statistics.median(times) if times else None,
            mean_final_polarization=statistics.fmean(r["final_polarization"] for r in rs),
            mean_abs_omega_final=statistics.fmean(r["mean_abs_omega_final"] for r in rs),
            mean_polarization_at_stimulus=_mean(r["polarization_at_stimulus"] for r in rs),
            common_sizes=statistics.mode(r["final_group_sizes"] for r in rs),
            failures=failure_counts(r.get("outcome") for r in rs),
            commits=" ".join(sorted({r.get("commit") or "?" for r in rs})),  # the code the runs were made at
        )
        out.append(agg)
    return out


def _true(v: Any) -> bool:
    """A boolean cell, as a row holds it: True, or "True" as the CSV reads back (empty in an older table)."""
    return v is True or v == "True"


def _mean(values: Iterable[Any]) -> float | None:
    vals = [v for v in values if v is not None]
    return statistics.fmean(vals) if vals else None


def _write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    cols: list[str] = []
    for r in rows:
        cols.extend(k for k in r if k not in cols)
    tmp = path.with_suffix(".tmp")
    with tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        w.writerows(rows)
    tmp.replace(path)


def format_table(agg: list[dict[str, Any]], keys: list[str]) -> str:
    def f(v: Any, spec: str) -> str:
        return "-" if v is None else format(v, spec)

    head = [
        *keys,
        "runs",
        "split rate",
        "95 % CI",
        "median split time (s)",
        "final polarization",
        "final mean abs(w) (rad/s)",
        "typical sizes",
        "failures",
    ]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for a in agg:
        cells = [str(a[k]) for k in keys] + [
            str(a["runs"]),
            f"{a['splits']}/{a['runs']} = {a['split_rate']:.0%}",
            f"[{a['ci95_low']:.2f}, {a['ci95_high']:.2f}]",
            f(a["median_split_time_s"], ".1f"),
            f(a["mean_final_polarization"], ".2f"),
            f(a["mean_abs_omega_final"], ".3f"),
            a["common_sizes"],
            a.get("failures", "-"),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def collect(
    req: SweepRequest, *, kept: dict[str, dict[str, Any]] | None = None
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Rebuild results.csv, aggregate.csv and aggregate.md from the finished cells. `kept`: rows by cell name
    (`committed_rows`, read before a sweep rewrote the table) for the cells with no finished run: with
    `swarmsplit results --run --preset`, the presets not run again keep their committed rows in a clone that has
    none of their runs."""
    keys = list(req.grid)
    kept = kept or {}
    rows = []
    for c in cells_of(req):
        s = _done(req, c)
        if s is not None:
            rows.append(row_of(s, keys))
        elif c.name in kept:
            rows.append(kept[c.name])
    if not rows:
        return [], []
    agg = aggregate(rows, keys)
    _write_csv(req.out / "results.csv", rows)
    _write_csv(req.out / "aggregate.csv", agg)
    (req.out / "aggregate.md").write_text(format_table(agg, keys) + "\n")
    title = ("" if "preset" in req.grid else f"preset {req.preset}, ") + f"{req.seeds} seeds per point"
    plot(agg, keys, req.out, title=title)
    plot_by_heading(rows, keys, req.out)
    return rows, agg


def request_of(out: Path) -> SweepRequest:
    """The request of the sweep kept in `out` (its sweep.json), to read its cells again."""
    try:
        meta = json.loads((out / "sweep.json").read_text())
    except (OSError, ValueError):
        raise ConfigError(f"{out}: not a sweep directory (no readable sweep.json)") from None
    return SweepRequest(
        out=out,
        conditions=meta.get("conditions", {}),
        grid=meta["grid"],
        seeds=meta["seeds"],
        seed_start=meta["seed_start"],
        preset=meta["preset"],
        scenario=meta["scenario"],
        fixed=meta["fixed"],
        transport=meta["transport"],
        controller=meta.get("controller", DEFAULT_CONTROLLER),
        progress=False,
    )


def combined_table(dirs: list[Path]) -> str:
    """One markdown table of several sweeps (`swarmsplit table`): a row per combination of each, labelled by
    what the sweep held fixed (or its directory), with the union of their varied fields. A sweep whose runs are
    not on disk (a committed study: its cells/ are not kept) gives the rows of its aggregate.csv."""
    reqs = [request_of(d) for d in dirs]
    keys = list(dict.fromkeys(k for r in reqs for k in r.grid))
    spans = {(r.seed_start, r.seeds) for r in reqs}  # the seeds join the label where the sweeps' seeds differ
    agg: list[dict[str, Any]] = []
    for req in reqs:
        rows = [row_of(s, list(req.grid)) for c in cells_of(req) if (s := _done(req, c)) is not None]
        combos = aggregate(rows, list(req.grid)) if rows else committed_aggregate(req.out)
        if not combos:
            raise ConfigError(f"{req.out}: no finished runs yet")
        parts = [f"scenario {req.scenario}"] if req.scenario and "scenario" not in req.grid else []
        parts += [f"{k}={v}" for k, v in req.fixed.items()]
        if req.controller != DEFAULT_CONTROLLER:
            parts.append(f"controller {controller_name(req.controller)}")
        if len(spans) > 1:
            parts.append(f"seeds {req.seed_start}-{req.seed_start + req.seeds - 1}")
        label = ", ".join(parts) or req.out.name
        for a in combos:
            agg.append({"sweep": label, **{k: a.get(k, "-") for k in keys}, **a})
    return format_table(agg, ["sweep", *keys])


_AGG_INTS = ("runs", "splits")
_AGG_FLOATS = (
    "split_rate",
    "ci95_low",
    "ci95_high",
    "median_split_time_s",
    "mean_final_polarization",
    "mean_abs_omega_final",
    "mean_polarization_at_stimulus",
)


def read_rows(path: Path) -> list[dict[str, str]]:
    """The rows of a sweep's CSV table (aggregate.csv or results.csv), as `_write_csv` wrote them."""
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def committed_rows(req: SweepRequest) -> dict[str, dict[str, Any]]:
    """The rows of the results.csv in the sweep's directory, by the name of the cell each is (rows of cells the
    request does not make are left out), typed again as `row_of` makes them where the tables read them: the
    varied fields as the cell holds them, the seed, and every scalar metric."""
    path = req.out / "results.csv"
    if not path.exists():
        return {}
    keys = list(req.grid)
    cells = {c.name: c for c in cells_of(req)}
    out: dict[str, dict[str, Any]] = {}
    for r in read_rows(path):
        cell = cells.get(row_cell(r))
        if cell is None:
            continue
        row: dict[str, Any] = dict(r)
        combo = dict(cell.combo)
        row.update({k: json.dumps(combo[k]) if isinstance(combo[k], list) else combo[k] for k in keys})
        row["seed"] = cell.seed
        row.update({k: _scalar(r.get(k)) for k in SCALARS if k in r})
        out[cell.name] = row
    return out


def _scalar(text: str | None) -> Any:
    """A scalar metric as results.csv holds it, read back: True/False, an int, a float, or None for empty."""
    if text in (None, ""):
        return None
    if text in ("True", "False"):
        return text == "True"
    try:
        return int(text)  # type: ignore[arg-type]
    except ValueError:
        return float(text)  # type: ignore[arg-type]


def committed_aggregate(out: Path) -> list[dict[str, Any]]:
    """The sweep's aggregate.csv as `collect` wrote it, typed again ([] where there is none)."""
    if not (out / "aggregate.csv").exists():
        return []
    rows: list[dict[str, Any]] = read_rows(out / "aggregate.csv")
    for r in rows:
        for k in _AGG_INTS:
            r[k] = int(r[k])
        for k in _AGG_FLOATS:
            r[k] = float(r[k]) if r.get(k) not in (None, "") else None
    return rows


def settle(
    fut: Any, cell: Cell, results: dict[str, RunSummary], on_done: Any, *, keep: Any = None, where: str = ""
) -> int:
    """One finished cell of either runner: its summary kept in `results` (and `keep(summary)` first), or its
    failure said and the rest going on; `on_done(summary or None)`. Returns 1 if it failed, else 0."""
    try:
        s = fut.result()
        if keep is not None:
            keep(s)
        results[cell.name] = s
        bad = not s.completed
    except Exception as exc:  # a broken cell is reported, the rest go on
        s, bad = None, True
        print(f"sweep: run {cell.name} failed{where}: {exc}", file=sys.stderr)
    if on_done is not None:
        on_done(s)
    return int(bad)


class CellRunner:
    """Runs cells on long-lived worker processes (the `spawn` start method: no fork of a process that may hold
    a zenoh session), at most `jobs` at a time; a worker serves many cells, so each pays its imports once.

    Ctrl-C or SIGTERM stops every worker by pid; unfinished cells have no completed summary and run again
    when the same sweep (or study) is resumed."""

    def __init__(self, jobs: int) -> None:
        ctx = multiprocessing.get_context("spawn")
        self.jobs = max(1, jobs)
        self.pool = ProcessPoolExecutor(max_workers=self.jobs, mp_context=ctx)

    def run(self, req: SweepRequest, cells: list[Cell], on_done: Any = None) -> tuple[dict[str, RunSummary], int]:
        """Run every cell; returns the summaries by cell name and the number of cells that failed.
        `on_done(summary or None)` is called as each finishes."""
        return self.run_many([(req, c) for c in cells], on_done)

    def run_many(self, work: list[tuple[SweepRequest, Cell]], on_done: Any = None) -> tuple[dict[str, RunSummary], int]:
        """`run` for cells of several sweeps at once (a study's conditions), the workers kept busy across them."""
        results: dict[str, RunSummary] = {}
        failed = 0
        it = iter(work)
        pending = {self._submit(r, c): c for r, c in itertools.islice(it, self.jobs * 2)}
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                failed += settle(fut, pending.pop(fut), results, on_done)
                nxt = next(it, None)
                if nxt is not None:
                    pending[self._submit(*nxt)] = nxt[1]
        return results, failed

    def _submit(self, req: SweepRequest, cell: Cell) -> Any:
        return self.submit(run_cell, req, cell)

    def submit(self, fn: Any, *args: Any) -> Any:
        """`fn(*args)` (a function of this package) handed to the pool, which may start a worker for it: started
        without the caller's main module, so that a script calling `swarmsplit.sweep` needs no `if __name__ ==
        "__main__":` guard (a spawned worker runs the main module again to find what it is sent)."""
        main = sys.modules.get("__main__")
        sys.modules["__main__"] = types.ModuleType("__main__")
        try:
            return self.pool.submit(fn, *args)
        finally:
            if main is not None:
                sys.modules["__main__"] = main

    def kill(self) -> None:
        workers = list(getattr(self.pool, "_processes", {}) or {})
        self.pool.shutdown(wait=False, cancel_futures=True)
        for pid in workers:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass

    def close(self) -> None:
        self.pool.shutdown(wait=True)

    def __enter__(self) -> CellRunner:
        self._old_term = signal.signal(signal.SIGTERM, _raise_interrupt)
        return self

    def __exit__(self, exc_type: Any, *_: Any) -> None:
        signal.signal(signal.SIGTERM, self._old_term)
        if exc_type is None:
            self.close()
        else:
            self.kill()


def run_cell_elsewhere(req: SweepRequest, cell: Cell, files: dict[str, str]) -> RunSummary:
    """One run on a machine that does not share this one's disk (a Dask worker): the scenario and preset files
    it names come with it (`files`: path -> text), its outputs stay in a temporary directory, and its summary
    comes back to be written here."""
    import tempfile

    with tempfile.TemporaryDirectory(prefix="swarmsplit-cell-") as tmp:
        local = dict(zip(files, (Path(tmp) / f"f{k}.toml" for k in range(len(files))), strict=True))
        for path, text in files.items():
            local[path].write_text(text)
        here = replace(
            req,
            scenario=str(local[req.scenario]) if req.scenario in local else req.scenario,
            preset=str(local[req.preset]) if req.preset in local else req.preset,
        )
        combo = tuple((k, str(local[v]) if k in RUN_KEYS and v in local else v) for k, v in cell.combo)
        # named as the user named them, not by the worker's copies
        return run_cell(
            here, replace(cell, combo=combo), out=Path(tmp) / "run", named=(cell, _run_choice(req, cell)[0])
        )


DASK_CONNECT_TIMEOUT_S = 10.0  # how long `--dask ADDRESS` tries to reach the scheduler before it says there is none


class DaskRunner:
    """Runs cells on an existing Dask distributed cluster (`swarmsplit sweep --dask ADDRESS`): the same cells,
    the same runs (a run is deterministic wherever it runs), their summaries written here as they come back.
    Workers need only this package installed; the scenario and preset files travel with each cell."""

    def __init__(self, address: str) -> None:
        try:
            from dask.distributed import Client
        except ImportError:
            raise ConfigError('--dask needs Dask distributed: pip install -e ".[dask]"') from None
        try:
            self.client = Client(address, timeout=f"{DASK_CONNECT_TIMEOUT_S}s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise ConfigError(f"--dask {address}: no Dask scheduler there ({exc})") from None

    def run(self, req: SweepRequest, cells: list[Cell], on_done: Any = None) -> tuple[dict[str, RunSummary], int]:
        from dask.distributed import as_completed

        named = [req.scenario, req.preset, *(v for k in RUN_KEYS for v in req.grid.get(k, []))]
        files = {p: Path(p).read_text() for p in named if isinstance(p, str) and Path(p).is_file()}
        futures = {self.client.submit(run_cell_elsewhere, req, c, files, pure=False): c for c in cells}
        results: dict[str, RunSummary] = {}
        failed = 0
        for fut in as_completed(futures):
            cell = futures[fut]  # the summary came back from elsewhere: written here
            failed += settle(
                fut, cell, results, on_done, keep=lambda s, c=cell: _write_summary(req, c, s), where=" on the cluster"
            )
        return results, failed

    def __enter__(self) -> DaskRunner:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.client.close()


def _write_summary(req: SweepRequest, cell: Cell, summary: RunSummary) -> None:
    where = req.out / "cells" / cell.name
    where.mkdir(parents=True, exist_ok=True)
    summary.write(where)


def write_request(req: SweepRequest) -> None:
    """sweep.json: what `request_of` reads back to tabulate the sweep's cells again."""
    (req.out / "sweep.json").write_text(
        json.dumps(
            {
                "grid": req.grid,
                "seeds": req.seeds,
                "seed_start": req.seed_start,
                "preset": req.preset,
                "controller": req.controller,
                "scenario": req.scenario,
                "fixed": req.fixed,
                "transport": req.transport,
                **({"conditions": req.conditions} if req.conditions else {}),
            },
            indent=2,
        )
        + "\n"
    )


def sweep(req: SweepRequest) -> tuple[list[dict[str, Any]], list[dict[str, Any]], int]:
    """Run every cell not yet done; returns (rows, aggregate, number of cells that failed)."""
    validate(req)
    output_dir(req.out)
    write_request(req)
    todo = [c for c in cells_of(req) if _done(req, c) is None]
    if stale := sum(_finished(req, c) is not None for c in todo):
        print(
            f"sweep: {stale} finished runs were made from another preset or scenario than it is now (edited "
            "since?): they run again",
            file=sys.stderr,
        )
    total = len(cells_of(req))
    bar = progress(total=total, initial=total - len(todo), unit="run", desc="sweep", enabled=req.progress)
    splits = [0, 0]

    def done(s: dict[str, Any] | None) -> None:
        splits[0] += bool(s and s.split)
        splits[1] += not (s and s.completed)
        bar.update(1)
        bar.set_postfix_str(f"splits {splits[0]}, failed {splits[1]}")

    if req.dask and req.record:
        raise ConfigError("--record keeps recordings where the runs are: not with --dask, whose workers are elsewhere")
    try:
        with DaskRunner(req.dask) if req.dask else CellRunner(req.jobs) as runner:
            _, failed = runner.run(req, todo, done)
    except KeyboardInterrupt:
        bar.close()
        collect(req)
        raise
    bar.close()
    rows, agg = collect(req)
    return rows, agg, failed


def _raise_interrupt(_signum: int, _frame: Any) -> None:
    raise KeyboardInterrupt


def _order(v: Any) -> tuple[int, Any]:
    """Numbers in numeric order (64 before 128), then everything else by its text."""
    return (0, v) if isinstance(v, int | float) and not isinstance(v, bool) else (1, str(v))


def plot(agg: list[dict[str, Any]], keys: list[str], out_dir: Path, title: str = "", prefix: str = "") -> list[Path]:
    """PNG plots of a 1- or 2-key sweep: split rate with its 95 % interval, split time, final polarization and
    final mean abs(w) (the criterion's 0.1 rad/s dashed), each against the first key, one line per value of the
    second key. A grid that varies the preset has the presets as the lines (2 keys) or a set of plots per preset,
    `<preset>_split_rate.png` (3 keys)."""
    if agg and keys and keys[0] == "preset" and len(keys) in (2, 3):
        if len(keys) == 2:
            return plot(agg, [keys[1], "preset"], out_dir, title, prefix)
        paths = []
        for preset in dict.fromkeys(a["preset"] for a in agg):
            mine = [a for a in agg if a["preset"] == preset]
            safe = Path(str(preset)).stem
            paths += plot(mine, keys[1:], out_dir, f"preset {preset}" + (f", {title}" if title else ""), f"{safe}_")
        return paths
    if not agg or not 1 <= len(keys) <= 2:
        return []
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x_key = keys[0]
    series_key = keys[1] if len(keys) == 2 else None
    lines: dict[Any, list[dict[str, Any]]] = {}
    for a in agg:
        lines.setdefault(a[series_key] if series_key else "", []).append(a)
    numeric = all(isinstance(a[x_key], int | float) and not isinstance(a[x_key], bool) for a in agg)
    labels = sorted({str(a[x_key]) for a in agg}) if not numeric else None

    def xs(rows: list[dict[str, Any]]) -> list[Any]:
        return [r[x_key] if numeric else labels.index(str(r[x_key])) for r in rows]  # type: ignore[union-attr]

    panels = [
        ("split_rate", "split success rate (95 % Wilson interval)", "split_rate.png"),
        ("median_split_time_s", "median split time (s), split runs only", "split_time.png"),
        ("mean_final_polarization", "mean final polarization", "final_polarization.png"),
        ("mean_abs_omega_final", "final mean abs(w) over the last 10 s (rad/s)", "final_omega.png"),
    ]
    paths = []
    for metric, ylabel, name in panels:
        fig, ax = plt.subplots(figsize=(6.5, 4), dpi=120)
        for label, rows in sorted(lines.items(), key=lambda kv: _order(kv[0])):
            rows = sorted(rows, key=lambda r: r[x_key] if numeric else str(r[x_key]))
            y = [math.nan if r[metric] is None else r[metric] for r in rows]
            kw = {"marker": "o", "label": f"{series_key} = {label}" if series_key else None}
            if metric == "split_rate":
                lo = [r["split_rate"] - r["ci95_low"] for r in rows]
                hi = [r["ci95_high"] - r["split_rate"] for r in rows]
                ax.errorbar(xs(rows), y, yerr=[lo, hi], capsize=3, **kw)
            else:
                ax.plot(xs(rows), y, **kw)
        if not numeric:
            ax.set_xticks(range(len(labels)), labels, rotation=20, fontsize=7)  # type: ignore[arg-type]
        if metric == "split_rate":
            ax.set_ylim(-0.02, 1.02)
        if metric == "mean_abs_omega_final":  # from a settled 0.06 to spinning at w_max: a log scale shows both
            ax.set_yscale("log")
            ax.axhline(0.1, color="grey", lw=0.8, ls="--")
        ax.set_xlabel(x_key)
        ax.set_ylabel(ylabel)
        if title:
            ax.set_title(title, fontsize=9)
        if series_key:
            ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
        fig.tight_layout()
        path = out_dir / f"{prefix}{name}"
        fig.savefig(path)
        plt.close(fig)
        paths.append(path)
    return paths


def plot_by_heading(rows: list[dict[str, Any]], keys: list[str], out_dir: Path) -> Path | None:
    """`split_by_heading.png`: every run at the flock's heading when the stimulus began (world frame), one
    ring per combination of the varied fields, filled when it split: does the outcome depend on where the
    stimulus finds the flock? None when no run reached t_on."""
    runs = [r for r in rows if r.get("flock_heading_at_t_on_deg") is not None]
    if not runs:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    combos = sorted({tuple(str(r[k]) for k in keys) for r in runs})
    fig = plt.figure(figsize=(6.5, 5.5), dpi=120)
    ax = fig.add_subplot(projection="polar")
    for ring, combo in enumerate(combos, start=1):
        mine = [r for r in runs if tuple(str(r[k]) for k in keys) == combo]
        for split, style in (
            (True, {"marker": "o", "color": "tab:green"}),
            (False, {"marker": "x", "color": "tab:red"}),
        ):
            th = [math.radians(r["flock_heading_at_t_on_deg"]) for r in mine if bool(r["split"]) == split]
            ax.scatter(th, [ring] * len(th), s=28, label="split" if split else "no split", **style)
    handles, labels = ax.get_legend_handles_labels()
    ax.legend(handles[:2], labels[:2], loc="lower left", bbox_to_anchor=(-0.15, -0.12), fontsize=8)
    ax.set_rticks(range(1, len(combos) + 1))
    ax.set_yticklabels([", ".join(c) if keys else "" for c in combos], fontsize=6)
    ax.set_rlim(0, len(combos) + 0.5)
    ax.set_title("flock heading at t_on (world frame), one ring per combination", fontsize=9)
    fig.tight_layout()
    path = out_dir / "split_by_heading.png"
    fig.savefig(path)
    plt.close(fig)
    return path
