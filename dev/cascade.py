"""A pairing cascade before the stimulus: how many robots follow someone just before t_on (`paired_before_t_on`) in
the runs whose flock is aligned at t_on and in those whose flock is not, group by group of a results.csv
(studies/ablate/robust_c_star/README.md). Prints a markdown table.

    python -m dev.cascade studies/results/robust-n20/results.csv
    python -m dev.cascade studies/ablate/robust_c_star/look/results.csv --by condition controller.pairing.c_star
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

from swarmsplit.tools.studies.sweep import read_rows

ALIGNED = "check_aligned_single_group_at_t_on"


def table(rows: list[dict[str, str]], by: list[str]) -> str:
    """One line per group of `by`: runs, runs not aligned at t_on, and the robots paired just before t_on (median,
    and the range in the unaligned runs)."""
    groups: dict[tuple[str, ...], list[dict[str, str]]] = {}
    for r in rows:
        groups.setdefault(tuple(r[c] for c in by), []).append(r)
    out = [
        f"| {' | '.join(by) or 'group'} | runs | not aligned at t_on | paired before t_on, aligned (median) "
        "| paired before t_on, not aligned (each) |",
        "|" + "---|" * (max(1, len(by)) + 4),
    ]
    for key, rs in groups.items():
        ok = [int(r["paired_before_t_on"]) for r in rs if r[ALIGNED] == "True"]
        bad = sorted(int(r["paired_before_t_on"]) for r in rs if r[ALIGNED] == "False")
        med = f"{statistics.median(ok):g}" if ok else "-"
        out.append(
            f"| {' | '.join(key) or 'all'} | {len(rs)} | {len(bad)} | {med} | {', '.join(map(str, bad)) or '-'} |"
        )
    return "\n".join(out)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m dev.cascade", description=__doc__.split("\n\n")[0])
    ap.add_argument("results", type=Path, help="a results.csv, as `swarmsplit sweep` writes it")
    ap.add_argument("--by", nargs="*", default=[], metavar="COLUMN", help="group the runs by these columns")
    args = ap.parse_args(argv)
    try:
        rows = read_rows(args.results)
    except OSError as e:
        ap.error(f"{args.results}: {e.strerror}")
    need = {"paired_before_t_on", ALIGNED, *args.by}
    missing = sorted(need - set(rows[0] if rows else ()))
    if missing:
        ap.error(f"{args.results}: no column {missing[0]!r}")
    print(table(rows, args.by))


if __name__ == "__main__":
    main()
