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

from support.typed_toml import ConfigError, to_toml

PACKAGES = ("swarmsplit", "eclipse-zenoh", "rerun-sdk", "numpy", "numba", "msgpack")


def provenance(argv: list[str] | None = None) -> dict[str, Any]:
    """Versions, the commit when run from a git checkout, the machine, the command line."""
    versions = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = None
    return {"versions": versions, **commit(), "machine": platform.machine(), "system": platform.system(),
            "numerics": numerics(), "command_line": shlex.join(argv if argv is not None else sys.argv)}  # fmt: skip


@functools.cache  # a property of the process: numpy fixes its loops at import
def numerics() -> str:
    """The class of machine whose runs are bit-identical to each other: the CPU architecture, the widest SIMD
    level numpy dispatches to on this CPU (x86-64 v2, v3 or v4), and the numpy and numba versions.

    numpy picks the vectorised loops of its functions by the CPU at import, and they may differ in the last
    bit from one level to the next: the trajectories of tests/unit/fingerprints.json made on an Intel Xeon
    differ on an AMD EPYC without AVX-512 (v3), every version the same. A seed's run is the same on every
    machine of one class (docs/architecture.md, "Determinism")."""
    import numba
    import numpy as np

    try:
        from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
    except ImportError:  # numpy < 2: the same tables under the old name
        from numpy.core._multiarray_umath import __cpu_dispatch__, __cpu_features__  # type: ignore[no-redef]
    found = [f for f in __cpu_dispatch__ if __cpu_features__.get(f)]
    levels = [f for f in found if f.startswith("X86_V")]
    simd = max(levels) if levels else ("+".join(found) or "baseline")
    return f"{platform.machine()} {simd} numpy {np.__version__} numba {numba.__version__}"


def commit() -> dict[str, Any]:
    """The commit of the checkout this code runs from, and whether it had changes not committed (None outside
    a checkout)."""
    here = Path(__file__).resolve().parents[1]

    def git(*args: str) -> str | None:
        try:
            r = subprocess.run(["git", "-C", str(here), *args], capture_output=True, text=True, timeout=10)
        except (OSError, subprocess.TimeoutExpired):
            return None
        return r.stdout.strip() if r.returncode == 0 else None

    head = git("rev-parse", "HEAD")
    if head is None:
        return {"commit": None, "dirty": None}
    return {"commit": head, "dirty": bool(git("status", "--porcelain", "--untracked-files=no"))}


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
