"""`swarmsplit results`: the headline studies behind docs/results.md, run from one plan and read into one table.

The plan (`studies/results/plan.toml`) lists sweeps over held-out seeds: each preset with the paper's controller
and with the flocking control, on each scenario, with the stimulus at each time. `swarmsplit results --run`
runs what is missing (each a resumable sweep in OUT/<name>/); `swarmsplit results` reads their aggregate.csv,
prints the table, and with `--write` writes OUT/results.md and the rates a run's verdict line quotes
(tools/experiment/rates.json). The table is built from the committed aggregate.csv files alone, so the docs'
table can be checked against them without running anything; `--docs PAGE` puts each table into the page's block
that names it (`refresh_page`). A preset changed after the plan's block was read is read on a fresh one: the plan
names it in `blocks` with its first seed, and each study of that preset says `block = NAME`.
"""

from __future__ import annotations

import json
import re
import statistics
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from swarmsplit.agents.config import DEFAULT_PRESET
from swarmsplit.runtime.typed_toml import ConfigError, parse_value
from swarmsplit.tools.studies.sweep import SweepRequest, collect, committed_rows, read_rows, sweep, write_request

RATES = Path(__file__).resolve().parent.parent / "experiment" / "rates.json"
CONTROLLERS = {"pairing": "pairing", "flocking": "flocking"}


@dataclass(frozen=True, slots=True)
class Study:
    """One sweep of the plan: a controller over a grid of presets and scenarios, with fixed fields."""

    name: str
    controller: str
    grid: dict[str, list[Any]]
    fix: dict[str, Any]
    column: str  # the table's column for this study's runs, e.g. "t_on 40 s" or "20 robots"
    seeds: int
    seed_start: int
    factor: str = ""  # a curve's: the field varied along its x axis (its grid's third key; "condition": named sets)
    label: str = ""  # a curve's: the x axis's label
    conditions: dict[str, dict[str, Any]] | None = None  # a curve whose factor is `condition`: what each sets
    beside: str = ""  # a curve drawn in another's figure (its control, dashed), by that curve's name


@dataclass(frozen=True, slots=True)
class Search:
    """A search (`swarmsplit optimize`) whose table and figure join the results: one whose chosen trial became a
    preset, or one that made none (its best trials are reported, none is named)."""

    dir: Path  # the study directory, with its committed trials.csv
    trials: int  # the trials it was planned to run
    preset: str | None = None  # the preset its chosen trial became (None: no preset)
    trial: int | None = None  # that trial's number
    reverted: tuple[str, ...] = ()  # fields of that trial the preset puts back to the paper's value (its ablation)
    changed: tuple[tuple[str, Any], ...] = ()  # fields of that trial the preset set later, each by a rule of its own


@dataclass(frozen=True, slots=True)
class Plan:
    studies: list[Study]
    seeds: int
    seed_start: int
    rates_column: str  # the column whose rates a run quotes (the scenario as it is)
    transpose: bool = False  # a row per condition and a column per preset, for a plan of many conditions
    claims_study: tuple[str, ...] = ()  # the studies whose runs measure the paper's claims (the paper's scenario)
    searches: tuple[Search, ...] = ()  # the searches whose tables and figures join the results
    ablations: tuple[Path, ...] = ()  # the ablations (`swarmsplit ablate` directories) whose tables join them
    curves: tuple[Study, ...] = ()  # split rate against one field, a line per preset, a panel per scenario

    @property
    def every_study(self) -> list[Study]:
        return [*self.studies, *self.curves]


def load_plan(path: Path) -> Plan:
    """The plan, validated: every study names a known controller, a grid of presets and scenarios, a column."""
    try:
        data = tomllib.loads(path.read_text())
    except OSError as e:
        raise ConfigError(f"{path}: cannot read the results plan ({e.strerror})") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: not valid TOML ({e})") from None
    seeds, start = data.get("seeds"), data.get("seed_start")
    if not isinstance(seeds, int) or not isinstance(start, int) or seeds < 1 or start < 0:
        raise ConfigError(f"{path}: seeds (>= 1) and seed_start (>= 0) must be integers")
    blocks = _blocks(data.get("blocks", {}), path)
    studies = []
    for i, s in enumerate(data.get("study", [])):
        where = f"{path}: study[{i}]"
        for key in ("name", "controller", "grid", "column"):
            if key not in s:
                raise ConfigError(f"{where}: missing field '{key}'")
        if s["controller"] not in CONTROLLERS:
            raise ConfigError(f"{where}.controller: {s['controller']!r} is not one of {sorted(CONTROLLERS)}")
        if set(s["grid"]) - {"preset", "scenario"} or not all(isinstance(v, list) for v in s["grid"].values()):
            raise ConfigError(f"{where}.grid: lists of preset and scenario only")
        studies.append(
            Study(
                name=s["name"],
                controller=s["controller"],
                grid=s["grid"],
                fix=s.get("fix", {}),
                column=s["column"],
                seeds=_own_int(s, "seeds", seeds, 1, where),
                seed_start=_own_start(s, start, blocks, where),
            )
        )
    curves = []
    for i, c in enumerate(data.get("curve", [])):
        where = f"{path}: curve[{i}]"
        for key in ("name", "controller", "grid", "factor", "label"):
            if key not in c:
                raise ConfigError(f"{where}: missing field '{key}'")
        if c["controller"] not in CONTROLLERS:
            raise ConfigError(f"{where}.controller: {c['controller']!r} is not one of {sorted(CONTROLLERS)}")
        grid = dict(c["grid"])
        if c["factor"] == "condition" and "condition" not in grid:
            grid["condition"] = list(c.get("conditions", {}))
        if set(grid) - {"preset", "scenario", c["factor"]} or not grid.get(c["factor"]):
            raise ConfigError(f"{where}.grid: lists of preset, scenario and the factor {c['factor']!r}")
        curves.append(
            Study(
                name=c["name"],
                controller=c["controller"],
                grid=grid,
                fix=c.get("fix", {}),
                column=c["label"],
                seeds=_own_int(c, "seeds", seeds, 1, where),
                seed_start=_own_start(c, start, blocks, where),
                factor=c["factor"],
                label=c["label"],
                conditions=c.get("conditions"),
                beside=c.get("beside", ""),
            )
        )
    if not studies and not curves:
        raise ConfigError(f"{path}: no [[study]] nor [[curve]]")
    names = [s.name for s in [*studies, *curves]]
    if len(set(names)) != len(names):
        raise ConfigError(f"{path}: study names repeat")
    searches = tuple(_search(d, f"{path}: search[{i}]") for i, d in enumerate(data.get("search", [])))
    ablations = tuple(_ablation(d, f"{path}: ablation[{i}]") for i, d in enumerate(data.get("ablation", [])))
    return Plan(
        studies,
        seeds,
        start,
        data.get("rates_column", ""),
        bool(data.get("transpose", False)),
        _claims_studies(data.get("claims_study", ()), names, path),
        searches,
        ablations,
        tuple(curves),
    )


def _own_int(entry: dict[str, Any], key: str, default: int, low: int, where: str) -> int:
    """A study's or curve's own seeds or seed_start (a preset read on a block of its own), else the plan's."""
    value = entry.get(key, default)
    if not isinstance(value, int) or isinstance(value, bool) or value < low:
        raise ConfigError(f"{where}.{key}: expected an integer >= {low}, got {value!r}")
    return value


def _blocks(value: Any, path: Path) -> dict[str, int]:
    """blocks: a name for each block of held-out seeds a preset is read on apart, with its first seed (a preset
    changed after the plan's block was read is read on a fresh one, in every study that names it)."""
    if not isinstance(value, dict):
        raise ConfigError(f"{path}: blocks: a table of names, each with its first seed")
    return {name: _own_int(value, name, 0, 0, f"{path}: blocks") for name in value}


def _own_start(entry: dict[str, Any], default: int, blocks: dict[str, int], where: str) -> int:
    """A study's or curve's first seed: its own seed_start, else its named block's, else the plan's."""
    if "block" not in entry:
        return _own_int(entry, "seed_start", default, 0, where)
    if "seed_start" in entry:
        raise ConfigError(f"{where}: block and seed_start both given: name one")
    if entry["block"] not in blocks:
        raise ConfigError(f"{where}.block: {entry['block']!r} is not one of the plan's blocks {sorted(blocks)}")
    return blocks[entry["block"]]


def _claims_studies(value: Any, names: list[str], path: Path) -> tuple[str, ...]:
    """claims_study: a study's name or a list of them (a preset read on another block has a study of its own)."""
    got = (value,) if isinstance(value, str) else value
    if not isinstance(got, (list, tuple)) or not all(isinstance(n, str) for n in got):
        raise ConfigError(f"{path}: claims_study: a study's name or a list of them")
    unknown = [n for n in got if n and n not in names]
    if unknown:
        raise ConfigError(f"{path}: claims_study: no study named {unknown[0]!r}")
    return tuple(n for n in got if n)


def _ablation(data: Any, where: str) -> Path:
    if not isinstance(data, dict) or set(data) != {"dir"} or not isinstance(data["dir"], str):
        raise ConfigError(f"{where}: a table with dir (a `swarmsplit ablate` directory) and nothing else")
    return Path(data["dir"])


def _search(data: Any, where: str) -> Search:
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: a table with dir and trials, and preset with trial where one became a preset")
    unknown = sorted(set(data) - {"dir", "trials", "preset", "trial", "reverted", "changed"})
    if unknown:
        raise ConfigError(f"{where}: unknown field '{unknown[0]}' (dir, trials, preset, trial, reverted, changed)")
    reverted = data.get("reverted", [])
    if (
        not isinstance(reverted, list)
        or not all(isinstance(k, str) for k in reverted)
        or (reverted and "preset" not in data)
    ):
        raise ConfigError(f"{where}.reverted: a list of the chosen trial's fields the preset puts back (with preset)")
    changed = data.get("changed", {})
    if (
        not isinstance(changed, dict)
        or not all(isinstance(v, (int, float, str, bool)) for v in changed.values())
        or (changed and "preset" not in data)
        or set(changed) & set(reverted)
    ):
        raise ConfigError(
            f"{where}.changed: a table of the chosen trial's fields the preset set later and their values (with"
            " preset; none of them reverted)"
        )
    kinds = {"dir": str, "trials": int} | ({"preset": str, "trial": int} if {"preset", "trial"} & set(data) else {})
    for key, kind in kinds.items():
        if not isinstance(data.get(key), kind) or isinstance(data.get(key), bool):
            raise ConfigError(f"{where}.{key}: missing or not {'an integer' if kind is int else 'a string'}")
    if data["trials"] < 1 or data.get("trial", 0) < 0:
        raise ConfigError(f"{where}: trials >= 1 and trial >= 0")
    return Search(
        Path(data["dir"]),
        data["trials"],
        data.get("preset"),
        data.get("trial"),
        tuple(reverted),
        tuple(sorted(changed.items())),
    )


def run_plan(
    plan: Plan,
    out: Path,
    *,
    jobs: int,
    only: list[str] | None = None,
    presets: list[str] | None = None,
    progress: bool = False,
    on_study: Callable[[Study], None] | None = None,
) -> None:
    """Run every study of the plan that is not finished (each a resumable sweep in out/<name>); `presets`: only
    these of each study's presets (a cell's id does not depend on the rest of the grid, so the full study later
    keeps them), then the study's tables again over every finished cell."""
    for s in plan.every_study:
        grid = dict(s.grid)
        if presets:
            grid["preset"] = [p for p in s.grid.get("preset", [DEFAULT_PRESET]) if p in presets]
        if (only and s.name not in only) or not grid.get("preset", True):
            continue
        if on_study:
            on_study(s)
        req = SweepRequest(
            out=out / s.name,
            grid=grid,
            seeds=s.seeds,
            seed_start=s.seed_start,
            jobs=jobs,
            fixed=s.fix,
            controller=CONTROLLERS[s.controller],
            progress=progress,
            conditions=dict(s.conditions or {}),
        )
        full = SweepRequest(
            out=req.out,
            grid=s.grid,
            seeds=s.seeds,
            seed_start=s.seed_start,
            fixed=s.fix,
            controller=CONTROLLERS[s.controller],
            progress=False,
            conditions=dict(s.conditions or {}),
        )
        # the other presets' committed rows, read before the sweep rewrites the table (never the rerun presets':
        # an interrupted rerun must not fill its gaps with rows of the code before)
        rerun = set(grid.get("preset", []))
        kept = {} if grid == s.grid else {k: r for k, r in committed_rows(full).items() if r.get("preset") not in rerun}
        sweep(req)
        if grid != s.grid:  # the study's own tables and sweep.json, over every preset that has finished
            write_request(full)
            collect(full, kept=kept)  # in a clone without their runs the other presets keep their rows


def cells(plan: Plan, out: Path) -> dict[tuple[str, str, str, str], dict[str, Any]]:
    """(controller, preset, scenario, column) -> {"splits", "runs", "wilson95", "failures"} from the studies'
    aggregate.csv files; a study not run yet gives nothing."""
    got: dict[tuple[str, str, str, str], dict[str, Any]] = {}
    for s in plan.studies:
        path = out / s.name / "aggregate.csv"
        if not path.exists():
            continue
        for row in read_rows(path):
            preset = row.get("preset") or s.grid.get("preset", ["?"])[0]
            scenario = row.get("scenario") or s.grid.get("scenario", ["paper"])[0]
            got[(s.controller, preset, scenario, s.column)] = {
                "splits": int(row["splits"]),
                "runs": int(row["runs"]),
                "wilson95": [float(row["ci95_low"]), float(row["ci95_high"])],
                "failures": row.get("failures", ""),
                "seeds": [s.seed_start, s.seed_start + s.seeds - 1],
                "commits": row.get("commits", ""),
            }
    return got


def _cell_text(c: dict[str, Any] | None) -> str:
    if c is None:
        return "not run"
    lo, hi = c["wilson95"]
    return f"{c['splits'] / c['runs']:.0%} [{lo:.0%}, {hi:.0%}]"


def planned(plan: Plan) -> list[tuple[str, str, str, str]]:
    """Every (controller, preset, scenario, column) the plan runs, in its order."""
    return [
        (s.controller, p, sc, s.column)
        for s in plan.studies
        for p in s.grid.get("preset", [DEFAULT_PRESET])
        for sc in s.grid.get("scenario", ["paper"])
    ]


def table(plan: Plan, out: Path) -> str:
    """The headline table: a row per preset and controller, a column per scenario and condition; each cell the
    split rate on the plan's held-out seeds with its 95 % Wilson interval ("not run" where the plan has it but
    its study has not run, blank where the plan has no such run)."""
    got, keys = cells(plan, out), planned(plan)
    columns = list(dict.fromkeys((sc, col) for _, _, sc, col in keys))
    scenarios = list(dict.fromkeys(sc for sc, _ in columns))
    columns.sort(key=lambda c: scenarios.index(c[0]))  # each scenario's conditions side by side, in plan order
    rows = list(dict.fromkeys((p, ctl) for ctl, p, _, _ in keys))
    rows.sort(key=lambda r: [k[1] for k in keys].index(r[0]))  # each preset's control beside it

    def text(p: str, ctl: str, sc: str, col: str) -> str:
        return _cell_text(got.get((ctl, p, sc, col))) if (ctl, p, sc, col) in keys else ""

    if plan.transpose:
        controllers = {ctl for _, ctl in rows}
        names = [f"`{p}`" + (f" ({ctl})" if len(controllers) > 1 else "") for p, ctl in rows]
        lines = ["| scenario | condition | " + " | ".join(names) + " |", "|---|---|" + "---|" * len(rows)]
        for sc, col in columns:
            lines.append(f"| `{sc}` | {col} | " + " | ".join(text(p, ctl, sc, col) for p, ctl in rows) + " |")
        return "\n".join(lines)
    head = ["preset", "controller", *[f"`{sc}`, {col}" for sc, col in columns]]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for p, ctl in rows:
        lines.append(f"| `{p}` | {ctl} | " + " | ".join(text(p, ctl, sc, col) for sc, col in columns) + " |")
    return "\n".join(lines)


def failures_table(plan: Plan, out: Path) -> str:
    """How the runs that did not split failed, per preset and scenario (the pairing controller, every column)."""
    got = cells(plan, out)
    lines = ["| preset | controller | scenario | condition | failures |", "|---|---|---|---|---|"]
    for (ctl, p, sc, col), c in got.items():
        lines.append(f"| `{p}` | {ctl} | `{sc}` | {col} | {c['failures'] or '-'} |")
    return "\n".join(lines)


def claims_table(plan: Plan, out: Path, studies: str | Sequence[str], scenario: str = "paper") -> str:
    """The paper's claims, measured run by run on studies of the plan (their results.csv), a column per preset:
    the flock aligned at t_on, the split, the subgroups in formation over the last 20 s, the robots settled."""
    by: dict[str, list[dict[str, str]]] = {}
    for study in [studies] if isinstance(studies, str) else studies:
        path = out / study / "results.csv"
        if not path.exists():
            return f"({study} not run)"
        for row in read_rows(path):
            if row.get("scenario", scenario) == scenario:
                by.setdefault(row["preset"], []).append(row)
    presets = list(by)

    def share(rows: list[dict[str, str]], key: str) -> str:
        return f"{sum(_true(r[key]) for r in rows)}/{len(rows)}"

    def median(values: list[float]) -> str:
        return f"{statistics.median(values):.1f} s" if values else "-"

    def sizes(rows: list[dict[str, str]]) -> str:
        counts: dict[str, int] = {}
        for r in rows:
            counts[r["final_group_sizes"]] = counts.get(r["final_group_sizes"], 0) + 1
        top = sorted(counts.items(), key=lambda kv: (-kv[1], kv[0]))[:3]
        return ", ".join(f"{k} ({n})" for k, n in top)

    def split_rows(rows: list[dict[str, str]]) -> list[dict[str, str]]:
        return [r for r in rows if _true(r["split"])]

    def mean(rows: list[dict[str, str]], key: str) -> float:
        return statistics.fmean(float(r[key]) for r in rows if r[key] not in ("", "None"))

    def least_window_polarization(rows: list[dict[str, str]]) -> str:
        split = split_rows(rows)
        return f"{min(float(r['min_group_polarization_window']) for r in split):.3f}" if split else "-"

    measures = [
        ("one aligned group at t_on (runs)", lambda rs: share(rs, "check_aligned_single_group_at_t_on")),
        ("mean polarization at t_on", lambda rs: f"{mean(rs, 'polarization_at_stimulus'):.2f}"),
        ("splits into two subgroups (runs)", lambda rs: share(rs, "split")),
        ("commonest final group sizes", sizes),
        ("median split time (split runs)", lambda rs: median([float(r["split_time_s"]) for r in split_rows(rs)])),
        ("least group polarization over the last 20 s (split runs)", least_window_polarization),
        ("every robot settled, mean abs(w) < 0.1 rad/s (runs)", lambda rs: share(rs, "check_omega_settled")),
        (
            "the least settled robot's mean abs(w), median over runs",
            lambda rs: f"{statistics.median(float(r['max_robot_abs_omega_final']) for r in rs):.3f} rad/s",
        ),
    ]
    lines = ["| claim | " + " | ".join(f"`{p}`" for p in presets) + " |", "|---|" + "---|" * len(presets)]
    for label, f in measures:
        lines.append(f"| {label} | " + " | ".join(f(by[p]) for p in presets) + " |")
    return "\n".join(lines)


# The criterion over the window (world/metrics.py) against the one that read the last instant alone: each change
# with the check that makes it, and the instant reading it replaced (columns of results.csv).
def _true(v: str) -> bool:
    return v == "True"


def criterion_changes(plan: Plan, out: Path) -> str:
    """What the headline criterion (the paper's four claims, world/metrics.py: HEADLINE) changes from the project's
    stricter one that came before it, run by run, per preset over every study of the plan with the paper's
    controller: how many runs each pass, and how many each change moves (a run may be moved by several)."""
    from swarmsplit.world.metrics import HEADLINE, STRICT

    formed = "subgroups_formed_by_t_off"
    before = [k for k in HEADLINE if k != formed] + list(STRICT)  # the checks of the criterion before this one
    counts: dict[str, dict[str, int]] = {}
    for s in plan.studies:
        path = out / s.name / "results.csv"
        if s.controller != "pairing" or not path.exists():
            continue
        for row in read_rows(path):
            if f"check_{formed}" not in row:  # a run judged before the headline existed
                continue
            c = counts.setdefault(row.get("preset") or s.grid["preset"][0], {})
            old = all(_true(row[f"check_{k}"]) for k in before)
            new = _true(row["split"])
            for key, moved in (
                ("runs", True),
                ("new", new),
                ("old", old),
                ("strict", _true(row["split_strict"])),
                ("added", new and not old),
                ("removed", old and not new),
            ):
                c[key] = c.get(key, 0) + moved
            for k in STRICT:  # passed by the paper's claims, failed by this check of the project's
                c[k] = c.get(k, 0) + (new and not _true(row[f"check_{k}"]))
            c[formed] = c.get(formed, 0) + (old and not _true(row[f"check_{formed}"]))
    presets = list(counts)
    rows = [
        ("runs", "runs"),
        ("split by the paper's four claims (the headline)", "new"),
        ("split by the criterion before it (apart before t_off, moving apart; no heading check at t_off)", "old"),
        ("split by both the headline and the stricter checks (`split_strict`)", "strict"),
        ("moved in by dropping the stricter checks: headline splits the older criterion refused", "added"),
        ("of the headline splits, failing: the stimulated robots apart for good before t_off", "split_during_stimulus"),
        ("of the headline splits, failing: the groups' centroids moving apart", "groups_moving_apart"),
        ("moved out by the headings apart at t_off: older splits the headline refuses", formed),
    ]
    lines = ["| | " + " | ".join(f"`{p}`" for p in presets) + " |", "|---|" + "---|" * len(presets)]
    lines += [f"| {label} | " + " | ".join(str(counts[p].get(key, 0)) for p in presets) + " |" for label, key in rows]
    return "\n".join(lines)


def curve_cells(curve: Study, out: Path) -> dict[tuple[str, str, Any], dict[str, Any]]:
    """(preset, scenario, factor's value) -> splits, runs, wilson95, failures of a curve's committed aggregate."""
    got: dict[tuple[str, str, Any], dict[str, Any]] = {}
    path = out / curve.name / "aggregate.csv"
    if not path.exists():
        return got
    for row in read_rows(path):
        preset = row.get("preset") or curve.grid.get("preset", [DEFAULT_PRESET])[0]
        scenario = row.get("scenario") or curve.grid.get("scenario", ["paper"])[0]
        raw = row.get(curve.factor)
        # a condition is named by its label, which may read as a number ("2"): kept as the text it is
        value = None if raw in (None, "") else raw if curve.factor == "condition" else parse_value(raw)
        got[(preset, scenario, value)] = {
            "splits": int(row["splits"]),
            "runs": int(row["runs"]),
            "wilson95": [float(row["ci95_low"]), float(row["ci95_high"])],
            "failures": row.get("failures", ""),
        }
    return got


def curve_table(curve: Study, out: Path) -> str:
    """A curve as a table: a row per value of its factor, a column per preset and scenario."""
    got = curve_cells(curve, out)
    presets, scenarios = curve.grid.get("preset", [DEFAULT_PRESET]), curve.grid.get("scenario", ["paper"])
    cols = [(p, sc) for sc in scenarios for p in presets]
    lines = [
        f"| {curve.label} | " + " | ".join(f"`{p}`, `{sc}`" for p, sc in cols) + " |",
        "|---|" + "---|" * len(cols),
    ]
    for v in curve.grid[curve.factor]:
        lines.append(f"| {v} | " + " | ".join(_cell_text(got.get((p, sc, v))) for p, sc in cols) + " |")
    return "\n".join(lines)


def plot_curve(curve: Study, out: Path, png: Path, beside: tuple[Study, ...] = ()) -> Path:
    """A curve as a figure: split rate against the factor with its 95 % Wilson interval, a line per preset, a
    panel per scenario; the curves `beside` it (its control) dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scenarios = curve.grid.get("scenario", ["paper"])
    values = curve.grid[curve.factor]
    numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)
    xs = values if numeric else list(range(len(values)))
    fig, axes = plt.subplots(
        1, len(scenarios), figsize=(4.2 * len(scenarios) + 1.6, 3.4), dpi=120, squeeze=False, sharey=True
    )
    lines = [(c, c.grid.get("preset", [DEFAULT_PRESET]), curve_cells(c, out)) for c in (curve, *beside)]
    count = sum(len(presets) for _, presets, _ in lines)
    span = (max(xs) - min(xs)) if len(xs) > 1 else 1.0
    dodge = 0.012 * span  # the lines side by side at each x, so that one's interval does not hide another's
    for ax, sc in zip(axes[0], scenarios, strict=True):
        k = 0
        for c, presets, got in lines:
            for p in presets:
                pts = [(x, got[(p, sc, v)]) for x, v in zip(xs, values, strict=True) if (p, sc, v) in got]
                style = {"ls": "-", "marker": "o"} if c is curve else {"ls": "--", "marker": "s"}
                label = p if c is curve else f"{p} ({c.controller})"
                k += 1
                if not pts:
                    continue
                x = [q[0] + (k - 1 - (count - 1) / 2) * dodge for q in pts]
                rate = [q[1]["splits"] / q[1]["runs"] for q in pts]
                lo = [r - q[1]["wilson95"][0] for r, q in zip(rate, pts, strict=True)]
                hi = [q[1]["wilson95"][1] - r for r, q in zip(rate, pts, strict=True)]
                ax.errorbar(x, rate, yerr=[lo, hi], ms=4, capsize=3, lw=1.2, label=label, color=f"C{k - 1}", **style)
        ax.set_title(f"scenario {sc}", fontsize=9)
        ax.set_xlabel(curve.label)
        if not numeric:
            ax.set_xticks(xs, [str(v) for v in values], fontsize=8)
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("split rate (95 % Wilson interval)")
    axes[0][-1].legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, frameon=False)
    fig.suptitle(f"{curve.label}: seeds {curve.seed_start}-{curve.seed_start + curve.seeds - 1} of each", fontsize=9)
    fig.tight_layout()
    fig.savefig(png)
    plt.close(fig)
    return png


def read_trials(search: Search, root: Path = Path()) -> list[dict[str, Any]]:
    """The search's trials.csv, read as `swarmsplit optimize` reads it to resume (tools/studies/optimize.py)."""
    from swarmsplit.tools.studies.optimize import read_trials as read

    path = root / search.dir / "trials.csv"
    try:
        return read(path)
    except OSError as e:
        raise ConfigError(f"search.dir: {path}: cannot read its trials ({e.strerror})") from None


def best_so_far(trials: list[dict[str, Any]]) -> list[float]:
    """The best score among the first k trials, for each k (0 until a trial completes)."""
    best, out = 0.0, []
    for t in trials:
        best = max(best, t["score"] or 0.0)
        out.append(best)
    return out


def search_table(search: Search, root: Path = Path()) -> str:
    """The search's account: trials run of those planned, complete and pruned, the best score after each
    quarter of the trials run (a plateau says where the ceiling lies), the three best trials and the one the
    preset is (where one is; where none is, trial 0, the base `swarmsplit optimize` starts from)."""
    trials = read_trials(search, root)
    complete = [t for t in trials if t["score"] is not None]
    ranked = sorted(complete, key=lambda t: -t["score"])
    curve = best_so_far(trials)
    conds = list(dict.fromkeys(c for t in trials for c in t["by_condition"]))

    def row(label: str, t: dict[str, Any]) -> str:
        per = " / ".join(str(t["by_condition"].get(c, "")) for c in conds)
        return f"| {label} | {t['trial']} | {t['splits']} / {t['runs']} ({per}) | {t['score']:.3f} |"

    by = " / ".join(conds)
    lines = [
        f"| search `{search.dir}` | trials run | complete | pruned | planned |",
        "|---|---|---|---|---|",
        f"| | {len(trials)} | {len(complete)} | {len(trials) - len(complete)} | {search.trials} |",
        "",
        "| trials run | " + " | ".join(str(k) for k in _quarters(len(trials))) + " |",
        "|---|" + "---|" * len(_quarters(len(trials))),
        "| best score so far | " + " | ".join(f"{curve[k - 1]:.3f}" for k in _quarters(len(trials))) + " |",
        "",
        f"| | trial | splits on the search seeds ({by}) | score |",
        "|---|---|---|---|",
    ]
    lines += [row(f"best {k + 1}", t) for k, t in enumerate(ranked[:3])]
    if search.preset is not None:
        notes = (
            [f"{', '.join(k.rsplit('.', 1)[-1] for k in search.reverted)} as in the paper"] if search.reverted else []
        )
        notes += [f"{k.rsplit('.', 1)[-1]} {v} by a later rule" for k, v in search.changed]
        back = f" ({'; '.join(notes)})" if notes else ""
        lines.append(row(f"`{search.preset}`{back}", chosen_trial(search, trials)))
    elif (base := next((t for t in complete if t["trial"] == 0), None)) is not None:
        lines.append(row("the base", base))  # what a search that made no preset is measured against
    return "\n".join(lines)


def chosen_trial(search: Search, trials: list[dict[str, Any]]) -> dict[str, Any]:
    """The complete trial the search's preset is, or an error naming the search and the trial."""
    chosen = next((t for t in trials if t["trial"] == search.trial), None)
    if chosen is None or chosen["score"] is None:
        raise ConfigError(f"search {search.dir}: trial {search.trial} is not a complete trial of its trials.csv")
    return chosen


def _quarters(n: int) -> list[int]:
    return sorted({max(1, round(n * q / 4)) for q in range(1, 5)}) if n else []


def plot_search(search: Search, png: Path, root: Path = Path()) -> Path:
    """The search trial by trial: each trial's split rate on the search seeds (a pruned one's when it was
    stopped), the best score so far (the 95 % Wilson lower bound a trial is ranked by), the chosen trial."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    trials = read_trials(search, root)
    fig, ax = plt.subplots(figsize=(8, 4), dpi=110)
    for state, style in (
        ("complete", {"marker": "o", "color": "C0"}),
        ("pruned", {"marker": "o", "facecolors": "none", "edgecolors": "C7"}),
    ):
        ts = [t for t in trials if t["state"] == state]
        ax.scatter(
            [t["trial"] for t in ts],
            [t["splits"] / t["runs"] for t in ts],
            s=18,
            label=(
                "complete: split rate on the search seeds" if state == "complete" else "pruned: split rate when stopped"
            ),
            **style,
        )
    ax.step(
        [t["trial"] for t in trials],
        best_so_far(trials),
        where="post",
        color="C3",
        label="best score so far (95 % Wilson lower bound)",
    )
    if search.preset is not None:
        chosen = chosen_trial(search, trials)
        ax.scatter(
            [chosen["trial"]],
            [chosen["splits"] / chosen["runs"]],
            s=90,
            marker="*",
            color="C1",
            zorder=3,
            label=f"trial {search.trial}: `{search.preset}`",
        )
    ax.set(
        xlabel="trial",
        ylabel="split rate",
        ylim=(0, 1),
        title=(f"{search.dir}: {len(trials)} of {search.trials} trials"),
    )
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png)
    plt.close(fig)
    return png


def _not_of_a_commit(study: Path) -> str:
    """The commits a study's committed runs name that are not clean commits ("abc1234+dirty"), or ""."""
    path = study / "aggregate.csv"
    if not path.exists():
        return ""
    bad = sorted({c for row in read_rows(path) for c in row.get("commits", "").split() if c.endswith("+dirty")})
    return " ".join(bad)


def rates(plan: Plan, out: Path, commit: str) -> dict[str, Any]:
    """rates.json: rates[scenario]["default"][preset] for the paper's controller in the plan's rates column, each
    with the commit its runs were made at (their aggregate's; `commit`, the one written at, where it has none)."""
    table_: dict[str, Any] = {}
    for (ctl, p, sc, col), c in cells(plan, out).items():
        if ctl == "pairing" and col == plan.rates_column:
            rate = {k: v for k, v in c.items() if k != "commits"}
            table_.setdefault(sc, {}).setdefault("default", {})[p] = {**rate, "commit": c["commits"] or commit}
    return {"rates": table_, "about": f"swarmsplit results --write, from {out}/*/aggregate.csv"}


def parts(plan: Plan, out: Path, root: Path = Path()) -> dict[str, str]:
    """Every table of OUT/results.md, by the name a page's markers give it (`refresh_page`): "table",
    "failures", "criterion", "claims" (a plan with a claims study), "search <dir name>" for each search and
    "ablation <dir name>" for each ablation."""
    got = {"table": table(plan, out), "failures": failures_table(plan, out), "criterion": criterion_changes(plan, out)}
    if not plan.studies:  # a plan of curves alone
        got = {}
    for curve in plan.curves:
        got[f"curve {curve.name}"] = curve_table(curve, out)
    if plan.claims_study:
        got["claims"] = claims_table(plan, out, plan.claims_study)
    for search in plan.searches:
        got[f"search {search.dir.name}"] = search_table(search, root)
    for ablation in plan.ablations:
        got[f"ablation {ablation.name}"] = ablation_table(root / ablation)
    return got


def ablation_table(out: Path) -> str:
    """An ablation's OUT/ablation.md (`swarmsplit ablate`) without its title: the line saying what it ran, and
    its table."""
    try:
        text = (out / "ablation.md").read_text()
    except OSError as e:
        raise ConfigError(
            f"ablation {out}: cannot read its ablation.md ({e.strerror}); run its swarmsplit ablate"
        ) from None
    return text.split("\n\n", 1)[1].strip("\n") if text.startswith("# ") else text.strip("\n")


# a generated block of a page: its opening marker names the part, the closing one ends it (invisible in markdown)
BLOCK = re.compile(
    r"^<!-- swarmsplit results: (?P<name>[^>]*?) -->\n(?P<body>.*?)^<!-- /swarmsplit results -->$", re.M | re.S
)


def other_plans_blocks(plan: Plan) -> Callable[[str], bool]:
    """The blocks a page may hold for another plan, which this plan's refresh leaves as they are: a plan of
    studies leaves the curves' blocks ("curve NAME"), a plan of curves alone the studies' (docs/robustness.md has
    both)."""
    if not plan.curves:
        return lambda name: name.startswith("curve ")
    if not plan.studies:
        return lambda name: not name.startswith("curve ")
    return lambda name: False


def refresh_page(
    page: Path, parts_: dict[str, str], *, write: bool = True, leave: Callable[[str], bool] = lambda name: False
) -> list[str]:
    """Put each part into every block of `page` that names it, so that a page's generated tables are the committed
    studies' without copying by hand; returns the names of the blocks whose text changed (write=False: would
    change, and the page is left as it is). A block naming no part, unless `leave` says it is another plan's,
    or an opening marker without its closing one, is an error naming the page and the line."""
    try:
        text = page.read_text()
    except OSError as e:
        raise ConfigError(f"--docs {page}: cannot read it ({e.strerror})") from None
    opened = [m.start() for m in re.finditer(r"^<!-- swarmsplit results: ", text, re.M)]
    blocks = list(BLOCK.finditer(text))
    # a block is unclosed where its opening marker matched no block, or a later one opened inside its body
    unclosed = sorted(
        set(opened) - {b.start() for b in blocks}
        | {b.start() for b in blocks if "<!-- swarmsplit results: " in b["body"]}
    )
    if unclosed:
        line = text.count("\n", 0, unclosed[0]) + 1
        raise ConfigError(f"{page}:{line}: a block opened with no '<!-- /swarmsplit results -->' after it")
    changed, pieces, at = [], [], 0
    for b in blocks:
        name = b["name"]
        if name not in parts_ and leave(name):
            continue
        if name not in parts_:
            line = text.count("\n", 0, b.start()) + 1
            raise ConfigError(f"{page}:{line}: no part '{name}' in the plan's results (it has {', '.join(parts_)})")
        body = parts_[name].strip("\n") + "\n"
        if body != b["body"]:
            changed.append(name)
        pieces += [text[at : b.start("body")], body]
        at = b.end("body")
    if changed and write:
        page.write_text("".join(pieces) + text[at:])
    return changed


def write(plan: Plan, out: Path, commit: str, parts_: dict[str, str]) -> tuple[Path, ...]:
    """Write out/results.md (`parts_`, the plan's tables as `parts` made them: the table, the failures, the
    criterion's changes, the searches' and the ablations'), the searches' figures and, for a plan with a rates
    column (the headline plan), tools/experiment/rates.json."""
    md = out / "results.md"
    unmade = [c for c in plan.every_study if _not_of_a_commit(out / c.name)]
    if unmade:
        where = out / unmade[0].name
        raise ConfigError(
            f"{where}: runs made at code that was not a commit ({_not_of_a_commit(where)}): make them again at a "
            "clean commit (swarmsplit results --run reruns what changed)"
        )
    figures = tuple(plot_search(s, out / f"search-{s.dir.name}.png") for s in plan.searches)
    figures += tuple(
        plot_curve(c, out, out / f"curve-{c.name}.png", tuple(b for b in plan.curves if b.beside == c.name))
        for c in plan.curves
        if not c.beside
    )
    md.write_text("\n\n".join(parts_.values()) + "\n")
    if not plan.rates_column:  # a plan of other studies (docs/robustness.md's): its table only
        return (md, *figures)
    RATES.write_text(json.dumps(rates(plan, out, commit), indent=1, sort_keys=True) + "\n")
    return md, *figures, RATES
