"""What a run records of how it was made, so that it can be made again (`swarmsplit run --from summary.json`)."""

from __future__ import annotations

import functools
import importlib.metadata
import platform
import shlex
import subprocess
import sys
from pathlib import Path
from typing import Any

from swarmsplit.runtime.typed_toml import ConfigError, to_toml

PACKAGES = ("swarmsplit", "eclipse-zenoh", "rerun-sdk", "numpy", "numba", "msgpack")


def provenance(argv: list[str] | None = None) -> dict[str, Any]:
    """Versions, the commit when run from a git checkout, the machine, the command line."""
    versions = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = None
    return {
        "versions": versions,
        **commit(),
        "machine": platform.machine(),
        "system": platform.system(),
        "numerics": numerics(),
        "cpu": cpu(),
        "environment": environment(),
        "command_line": shlex.join(argv if argv is not None else sys.argv),
    }


@functools.cache
def numerics() -> str:
    """The class of machine whose runs are bit-identical to each other: the CPU architecture.

    Nothing on a run's path computes a float whose last bit the CPU's vector width, the C library's build or
    the numpy and numba versions can change (docs/architecture.md, "Determinism"; held by
    tests/unit/test_architecture.py): the elementary functions are runtime/detmath.py's, the random draws
    world/draws.py's. Every x86-64 machine gives the same trajectories; another architecture is its own class
    until its fingerprints are shown to be the same."""
    return platform.machine()


@functools.cache  # a property of the process: numpy fixes its loops at import
def cpu() -> dict[str, Any]:
    """What this CPU and its libraries would have picked (numpy's widest SIMD level, the CPU's name): not what a
    run depends on, but what to compare if two machines ever disagree."""
    import numba

    try:
        from numpy._core._multiarray_umath import __cpu_baseline__, __cpu_dispatch__, __cpu_features__
    except ImportError:  # numpy < 2: the same tables under the old name
        from numpy.core._multiarray_umath import (  # type: ignore[no-redef]
            __cpu_baseline__,
            __cpu_dispatch__,
            __cpu_features__,
        )
    found = [f for f in __cpu_dispatch__ if __cpu_features__.get(f)] or list(__cpu_baseline__)
    levels = [f for f in found if f.startswith("X86_V")]
    name = "unknown"
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
        name = next((ln.split(":", 1)[1].strip() for ln in lines if ln.startswith("model name")), name)
    except OSError:
        pass
    simd = max(levels) if levels else ("+".join(found) or "baseline")
    libc = "-".join(platform.libc_ver()) or "unknown"
    return {"model": name, "numpy_simd": simd, "numba_target": numba.config.CPU_NAME or "host", "libc": libc}


@functools.cache  # what is installed does not change while a process runs
def environment() -> dict[str, Any]:
    """Every installed distribution and its version, and whether they are exactly the lock's
    (requirements/lock.txt, the versions CI and the README's test command install)."""
    installed = {}
    for dist in importlib.metadata.distributions():
        name = (dist.metadata["Name"] or "").lower().replace("_", "-")
        if name:
            installed[name] = dist.version
    lock = Path(__file__).resolve().parents[2] / "requirements" / "lock.txt"
    locked = read_lock(lock) if lock.exists() else {}
    differ = sorted(f"{k} {installed.get(k)} (lock: {v})" for k, v in locked.items() if installed.get(k, v) != v)
    return {
        "packages": dict(sorted(installed.items())),
        "lock": "requirements/lock.txt" if locked else None,
        "matches_lock": (not differ) if locked else None,
        "differs_from_lock": differ,
    }


def read_lock(path: Path) -> dict[str, str]:
    """name -> version of every `name==version` line of a lock file that applies to this interpreter (its
    environment marker, if any, evaluated); hashes and comments ignored."""
    from packaging.markers import Marker

    out = {}
    for line in path.read_text().splitlines():
        line = line.split("#", 1)[0].strip().rstrip("\\").strip()
        spec, _, marker = line.partition(";")
        name, sep, version = spec.partition("==")
        if sep and (not marker.strip() or Marker(marker.strip()).evaluate()):
            out[name.strip().lower().replace("_", "-").split("[", 1)[0]] = version.strip()
    return out


# changes that leave a run's code and inputs clean: the reports, figures and tables that studies write
NOT_INPUTS = (
    ":(exclude,glob)**/*.md",
    ":(exclude,glob)**/*.png",
    ":(exclude,glob)**/*.csv",
    ":(exclude,glob)studies/**/*.json",
    ":(exclude)tools/experiment/rates.json",
)


def commit() -> dict[str, Any]:
    """The commit of the checkout this code runs from, and whether its code or inputs had changes not committed
    (a study rewriting its tables as it goes does not count; None outside a checkout)."""
    here = Path(__file__).resolve().parents[2]

    def git(*args: str) -> str | None:
        try:
            r = subprocess.run(["git", "-C", str(here), *args], capture_output=True, text=True, timeout=10)
        except (OSError, subprocess.TimeoutExpired):
            return None
        return r.stdout.strip() if r.returncode == 0 else None

    head = git("rev-parse", "HEAD")
    if head is None:
        return {"commit": None, "dirty": None}
    return {"commit": head, "dirty": bool(git("status", "--porcelain", "--untracked-files=no", "--", ".", *NOT_INPUTS))}


def replay_files(summary_path: Path, out: Path) -> tuple[Path, Path, dict[str, Any]]:
    """From a run's summary: its scenario and preset, as resolved, written into `out` as TOML files, and the
    summary. ConfigError when the file is not a summary that says them."""
    import json

    try:
        summary = json.loads(Path(summary_path).read_text())
    except FileNotFoundError:
        raise ConfigError(f"--from {summary_path}: no such file") from None
    except (OSError, ValueError, UnicodeDecodeError) as exc:
        raise ConfigError(f"--from {summary_path}: not a summary.json ({exc})") from None
    if not isinstance(summary, dict) or not all(k in summary for k in ("scenario_config", "controller_config")):
        raise ConfigError(f"--from {summary_path}: has no scenario_config and controller_config to run again")
    out.mkdir(parents=True, exist_ok=True)
    scenario, preset = out / "scenario.toml", out / "preset.toml"
    scenario.write_text(f"# the scenario of {summary_path}\n" + to_toml(summary["scenario_config"]))
    preset.write_text(f"# the preset of {summary_path}\n" + to_toml(summary["controller_config"]))
    return scenario, preset, summary
