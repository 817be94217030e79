"""`swarmsplit ablate`: what each field in which two presets differ is worth, in one sweep and one table.

For two presets A (`--preset`) and B (`--against`), every field whose value differs is tried alone both ways:
A with that field reverted to B's value, and B with that field set to A's value; A and B themselves are the
two baselines. Each variant is a complete preset file (OUT/variants/), all variants run on the same seeds as
one sweep (OUT/cells, resumable like any sweep), and OUT/ablation.md says, for each variant, its split rate
with its 95 % Wilson interval and how far it moved from the baseline it was made from. A variant that does
not validate alone (a field that needs another, e.g. `announce_recruit` without `announce_stimulus`) is
listed with the reason instead of a rate.

    swarmsplit ablate --out studies/ablate/calibrated --preset calibrated --against paper --seeds 50
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from swarmsplit.agents.config import DEFAULT_PRESET, load_preset
from swarmsplit.runtime.typed_toml import ConfigError, output_dir, to_dict, to_toml
from swarmsplit.tools.studies.sweep import CONDITION, SweepRequest, sweep, wilson
from swarmsplit.world.metrics import failure_counts

IGNORED = ("name", "description")  # what a preset says of itself, not what it does


@dataclass(frozen=True, slots=True)
class Variant:
    """One preset of the ablation: a baseline (`field` empty) or a baseline with one field of the other preset."""

    label: str  # "A", "B", "A without f" or "B with f"
    base: str  # "A" or "B": the baseline it moves from
    field: str = ""  # the dotted field changed, "" for a baseline
    value: Any = None  # the value it was given
    path: Path | None = None  # its preset file (None: it does not validate alone)
    invalid: str = ""  # why it does not validate alone


@dataclass(slots=True)
class AblationRequest:
    out: Path
    preset: str = DEFAULT_PRESET
    against: str = "paper"
    scenario: str | None = None
    fixed: dict[str, Any] = field(default_factory=dict)  # scenario fields held in every run (--fix)
    seeds: int = 50
    seed_start: int = 0
    jobs: int = 2
    progress: bool = True
    dask: str | None = None
    conditions: dict[str, dict[str, Any]] = field(default_factory=dict)  # each a set of fields (sweep's conditions)


def flat(data: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """A preset's tables as dotted fields: {"pairing.c_star": 0.8, ...}."""
    out: dict[str, Any] = {}
    for k, v in data.items():
        if isinstance(v, dict):
            out |= flat(v, f"{prefix}{k}.")
        elif f"{prefix}{k}" not in IGNORED:
            out[f"{prefix}{k}"] = v
    return out


def differing(a: dict[str, Any], b: dict[str, Any]) -> list[str]:
    """The fields whose values differ between two presets, in the order of the first."""
    fa, fb = flat(a), flat(b)
    return [k for k in fa if fa[k] != fb.get(k)]


def unflat(fields: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, v in fields.items():
        node = out
        *tables, name = key.split(".")
        for t in tables:
            node = node.setdefault(t, {})
        node[name] = v
    return out


def variants(req: AblationRequest) -> list[Variant]:
    """The two baselines and, for each differing field, the first with it reverted and the second with it added;
    each written as a complete preset file in OUT/variants/ (or marked invalid)."""
    a, b = to_dict(load_preset(req.preset)), to_dict(load_preset(req.against))
    fields = differing(a, b)
    if not fields:
        raise ConfigError(f"--against {req.against}: the same fields as --preset {req.preset}: nothing to ablate")
    where = req.out / "variants"
    where.mkdir(parents=True, exist_ok=True)
    fa, fb = flat(a), flat(b)

    def made(label: str, base: str, fields_now: dict[str, Any], key: str = "", value: Any = None) -> Variant:
        name = f"v{len(made_list):02d}"
        path = where / f"{name}.toml"
        data = {"name": name, "description": label, **unflat(fields_now)}
        path.write_text(f"# swarmsplit ablate: {label}\n" + to_toml(data))
        try:
            load_preset(str(path))
        except ConfigError as exc:
            path.unlink()
            return Variant(label, base, key, value, None, str(exc).split(": ", 1)[-1])
        return Variant(label, base, key, value, path)

    made_list: list[Variant] = []
    for label, base, now in ((f"{req.preset}", "A", fa), (f"{req.against}", "B", fb)):
        made_list.append(made(label, base, now))
    for key in fields:
        made_list.append(
            made(f"{req.preset} with {key} as in {req.against}", "A", fa | {key: fb.get(key)}, key, fb.get(key))
        )
        made_list.append(made(f"{req.against} with {key} as in {req.preset}", "B", fb | {key: fa[key]}, key, fa[key]))
    return made_list


def ablate(req: AblationRequest) -> list[dict[str, Any]]:
    """Run (or resume) the ablation; returns its table's rows (also in OUT/ablation.md and ablation.csv)."""
    output_dir(req.out)
    all_variants = variants(req)
    runnable = [v for v in all_variants if v.path is not None]
    grid = {"preset": [str(v.path) for v in runnable]}
    sw = SweepRequest(
        out=req.out,
        grid=grid,
        seeds=req.seeds,
        seed_start=req.seed_start,
        jobs=req.jobs,
        scenario=req.scenario,
        fixed=req.fixed,
        progress=req.progress,
        dask=req.dask,
        conditions=dict(req.conditions),
    )
    rows, _agg, failed = sweep(sw)
    if failed:
        raise ConfigError(f"{failed} runs of the ablation failed; run the same command again to retry them")
    by_preset: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        by_preset.setdefault(str(r["preset"]), []).append(r)
    table = []
    base_rate: dict[str, float] = {}
    for v in all_variants:
        runs = by_preset.get(str(v.path), []) if v.path else []
        k, n = sum(bool(r["split"]) for r in runs), len(runs)
        rate = k / n if n else None
        if not v.field and rate is not None:
            base_rate[v.base] = rate
        lo, hi = wilson(k, n) if n else (None, None)
        each = {  # the splits under each condition, for ablation.csv (the rate pools them)
            f"splits:{c}": sum(bool(r["split"]) for r in runs if r.get(CONDITION) == c) for c in req.conditions
        }
        table.append(
            {
                "variant": v.label,
                "baseline": req.preset if v.base == "A" else req.against,
                "field": v.field,
                "value": v.value,
                "splits": k,
                "runs": n,
                "split_rate": rate,
                "ci95_low": lo,
                "ci95_high": hi,
                "invalid": v.invalid,
                "failures": failure_counts(r.get("outcome") for r in runs) if runs else "",
                **each,
            }
        )
    for row, v in zip(table, all_variants, strict=True):
        ref = base_rate.get(v.base)
        row["change_points"] = (
            None if not v.field or row["split_rate"] is None or ref is None else round(100 * (row["split_rate"] - ref))
        )
    write_table(req, table)
    return table


def write_table(req: AblationRequest, table: list[dict[str, Any]]) -> None:
    where = f"scenario {req.scenario or 'paper'}" + "".join(f", {k} = {v}" for k, v in req.fixed.items())
    if req.conditions:
        where += f", under {len(req.conditions)} conditions pooled ({', '.join(req.conditions)})"
    lines = [
        f"# Ablation: {req.preset} against {req.against}",
        "",
        f"{where}; seeds {req.seed_start}-{req.seed_start + req.seeds - 1}; each differing field alone, reverted "
        f"in {req.preset} and added to {req.against}; change in points of split rate from the baseline.",
        "",
        "| variant | value | split rate | 95 % CI | change | failures |",
        "|---|---|---|---|---|---|",
    ]
    for r in table:
        if r["invalid"]:
            lines.append(f"| {r['variant']} | {json.dumps(r['value'])} | not valid alone: {r['invalid']} | | | |")
            continue
        change = "" if r["change_points"] is None else f"{r['change_points']:+d}"
        value = json.dumps(r["value"]) if r["field"] else ""
        rate = f"{r['splits']}/{r['runs']} = {r['split_rate']:.0%}"
        lines.append(
            f"| {r['variant']} | {value} | {rate} | [{r['ci95_low']:.2f}, {r['ci95_high']:.2f}] | {change} | "
            f"{r['failures']} |"
        )
    (req.out / "ablation.md").write_text("\n".join(lines) + "\n")
    with (req.out / "ablation.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(table[0]))
        w.writeheader()
        w.writerows({**r, "value": json.dumps(r["value"])} for r in table)
