"""Two presets on the same seeds, seed by seed: how many seeds split with one and not the other, in each cell and
pooled, and the two-sided sign test on those discordant seeds (a paired reading, tighter than two intervals side by
side: studies/ablate/robust_flock_memory/README.md).

Each cell is a results.csv (as `swarmsplit sweep` writes it) with an optional `COLUMN=VALUE` filter on its rows;
`--pair A B` names a cell of each preset, and the two must hold the same seeds.

    python -m dev.paired --pair studies/results/robust-t40/results.csv:scenario=paper \\
        studies/ablate/robust_flock_memory/heldout/results.csv:condition=t40
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from swarmsplit.tools.studies.sweep import read_rows


def cell(spec: str) -> dict[int, bool]:
    """seed -> whether it split, of the rows of PATH[:COLUMN=VALUE] (ValueError: a bad cell, in one line)."""
    path, _, where = spec.partition(":")
    column, _, value = where.partition("=")
    if where and not value:
        raise ValueError(f"{spec}: a filter is COLUMN=VALUE")
    try:
        rows = read_rows(Path(path))
    except OSError as e:
        raise ValueError(f"{path}: {e.strerror}") from None
    if rows and not {"seed", "split"} <= set(rows[0]):
        raise ValueError(f"{path}: not a results.csv (no seed and split columns)")
    if column and rows and column not in rows[0]:
        raise ValueError(f"{spec}: no column {column!r} (columns: {', '.join(rows[0])})")
    got: dict[int, bool] = {}
    for r in rows:
        if column and r[column] != value:
            continue
        seed = int(r["seed"])
        if seed in got:
            raise ValueError(f"{spec}: seed {seed} twice: the rows of more than one cell (filter by COLUMN=VALUE)")
        got[seed] = r["split"] == "True"
    if not got:
        raise ValueError(f"{spec}: no rows")
    return got


def sign_test(a: int, b: int) -> float:
    """Two-sided exact sign test of a against b discordant seeds (1 when there are none)."""
    n, k = a + b, min(a, b)
    return min(1.0, 2.0 * sum(math.comb(n, i) for i in range(k + 1)) / 2.0**n) if n else 1.0


def paired_table(pairs: list[list[str]], na: str, nb: str) -> str:
    """The markdown table of each pair of cells and the pooled sign test."""
    out = [f"| cell | {na} | {nb} | only {na} | only {nb} |", "|---|---|---|---|---|"]
    only_a = only_b = 0
    for spec_a, spec_b in pairs:
        a, b = cell(spec_a), cell(spec_b)
        if set(a) != set(b):
            raise ValueError(f"{spec_a} and {spec_b} hold other seeds")
        oa = sum(a[s] and not b[s] for s in a)
        ob = sum(b[s] and not a[s] for s in a)
        only_a, only_b = only_a + oa, only_b + ob
        label = spec_b.partition(":")[2] or spec_b
        out.append(f"| {label} | {sum(a.values())}/{len(a)} | {sum(b.values())}/{len(b)} | {oa} | {ob} |")
    p = sign_test(only_a, only_b)
    return "\n".join([*out, "", f"pooled: only {na} {only_a}, only {nb} {only_b}; two-sided sign test p = {p:.3f}"])


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m dev.paired", description=__doc__.split("\n\n")[0])
    ap.add_argument("--pair", nargs=2, action="append", required=True, metavar=("A", "B"), help="a cell of each")
    ap.add_argument("--names", nargs=2, default=("A", "B"), metavar=("A", "B"), help="the two presets' names")
    args = ap.parse_args(argv)
    try:
        print(paired_table(args.pair, *args.names))
    except ValueError as e:
        ap.error(str(e))


if __name__ == "__main__":
    main()
