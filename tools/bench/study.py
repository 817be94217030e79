"""`swarmsplit bench --study`: how many runs of the paper's scenario a study gets through a minute.

A study is `swarmsplit sweep --transport inproc` (every controller in the worker's process). Each measurement
times whole sweeps, as a user waits for them, of K and of 2K runs in fresh directories: the marginal rate
K / (T(2K) - T(K)) is the runs a minute a longer study gets once its fixed costs (starting the workers, the
plots at the end) are paid, and 2K / T(2K) the rate of the longer sweep as it is. With `--baseline COMMIT`
the same sweeps of that commit's code (checked out into a temporary worktree, run with this interpreter, the
one difference) run beside this code's, alternating, in one invocation: on a machine whose speed moves from
one hour to the next, only a ratio measured side by side means anything.
"""

from __future__ import annotations

import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from swarmsplit.runtime.progress import progress as show_progress
from swarmsplit.runtime.typed_toml import ConfigError
from swarmsplit.tools.bench.system import square_for


def repository() -> Path:
    """The git checkout this code runs from (for --baseline)."""
    here = Path(__file__).resolve().parents[2]
    r = subprocess.run(["git", "-C", str(here), "rev-parse", "--show-toplevel"], capture_output=True, text=True)
    if r.returncode != 0:
        raise ConfigError("--baseline needs this code to run from a git checkout (it checks the commit out beside)")
    return Path(r.stdout.strip())


@contextmanager
def checked_out(commit: str) -> Iterator[Path]:
    """A temporary worktree of `commit`, removed afterwards."""
    repo = repository()
    tmp = Path(tempfile.mkdtemp(prefix="swarmsplit-baseline-"))
    r = subprocess.run(
        ["git", "-C", str(repo), "worktree", "add", "--detach", str(tmp / "code"), commit],
        capture_output=True,
        text=True,
    )
    if r.returncode != 0:
        shutil.rmtree(tmp, ignore_errors=True)
        raise ConfigError(f"--baseline {commit!r}: not a commit of {repo} ({r.stderr.strip()[-200:]})")
    try:
        yield tmp / "code"
    finally:
        subprocess.run(
            ["git", "-C", str(repo), "worktree", "remove", "--force", str(tmp / "code")], capture_output=True
        )
        shutil.rmtree(tmp, ignore_errors=True)


def time_sweep(code: Path | None, n: int, runs: int, jobs: int, preset: str) -> float:
    """Wall time (s) of one sweep of `runs` seeds at N robots (the paper's density), by the code in `code` (None:
    this code)."""
    with tempfile.TemporaryDirectory(prefix="swarmsplit-study-") as tmp:
        cmd = [
            sys.executable,
            "-m",
            "swarmsplit.tools.cli",
            "sweep",
            "--out",
            str(Path(tmp) / "sweep"),
            "--seeds",
            str(runs),
            "--jobs",
            str(jobs),
            "--preset",
            preset,
            "--quiet",
            "--fix",
            f"run.robots={n}",
            "--fix",
            f"init.square_m={square_for(n):.6g}",
        ]
        t0 = time.perf_counter()
        r = subprocess.run(cmd, cwd=code or tmp, capture_output=True, text=True)
        wall = time.perf_counter() - t0
    if r.returncode != 0:
        who = f"the baseline at {code}" if code else "this code"
        raise RuntimeError(f"the sweep of {who} failed: {r.stderr.strip()[-1500:]}")
    return wall


def study_bench(
    *,
    robots: list[int],
    runs: dict[int, int],
    jobs: int,
    repeats: int,
    preset: str,
    baseline: str | None,
    progress: bool = True,
) -> dict[str, Any]:
    """Runs a minute for this code (and the baseline), at each N, medians over `repeats` alternations."""

    codes = ["current", "baseline"] if baseline else ["current"]
    bar = show_progress(
        total=len(robots) * repeats * len(codes) * 2, unit="sweep", desc="study bench", enabled=progress
    )
    rows = []
    with checked_out(baseline) if baseline else _nothing() as base_dir:
        dirs = {"current": None, "baseline": base_dir}
        for n in robots:
            k = runs[n]
            got: dict[str, dict[str, list[float]]] = {c: {"k": [], "2k": []} for c in codes}
            for rep in range(repeats):
                for code in codes if rep % 2 == 0 else codes[::-1]:  # alternate which goes first
                    for size, key in ((k, "k"), (2 * k, "2k")):
                        got[code][key].append(time_sweep(dirs[code], n, size, jobs, preset))
                        bar.update(1)
            row: dict[str, Any] = {"robots": n, "runs": k, "jobs": jobs, "repeats": repeats}
            for code in codes:
                tk, t2k = statistics.median(got[code]["k"]), statistics.median(got[code]["2k"])
                row[code] = {
                    "sweep_k_s": tk,
                    "sweep_2k_s": t2k,
                    "marginal_runs_per_min": 60.0 * k / max(t2k - tk, 1e-9),
                    "runs_per_min": 60.0 * 2 * k / t2k,
                    "all_s": got[code],
                }
            if baseline:
                cur, bas = row["current"], row["baseline"]
                row["ratio_marginal"] = cur["marginal_runs_per_min"] / bas["marginal_runs_per_min"]
                row["ratio"] = row["current"]["runs_per_min"] / row["baseline"]["runs_per_min"]
            rows.append(row)
    bar.close()
    return {"preset": preset, "baseline": baseline, "study": rows}


@contextmanager
def _nothing() -> Iterator[None]:
    yield None


def format_study(res: dict[str, Any]) -> str:
    base = res.get("baseline")
    head = "| N | runs (K, 2K) | runs/min, marginal | runs/min, 2K sweep |"
    if base:
        head += f" baseline {base[:10]}: marginal | baseline: 2K sweep | ratio, marginal | ratio, 2K sweep |"
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in res["study"]:
        c = r["current"]
        line = f"| {r['robots']} | {r['runs']}, {2 * r['runs']} | {c['marginal_runs_per_min']:.1f} | "
        line += f"{c['runs_per_min']:.1f} |"
        if base:
            b = r["baseline"]
            line += (
                f" {b['marginal_runs_per_min']:.1f} | {b['runs_per_min']:.1f} | {r['ratio_marginal']:.2f} | "
                f"{r['ratio']:.2f} |"
            )
        lines.append(line)
    return "\n".join(lines)
