"""`swarmsplit bench --scale`: how an in-process run's cost grows with the swarm, up to thousands of robots.

For each N, one in-process run of the paper's scenario at the paper's density (the start square grows as sqrt(N)),
each in a fresh interpreter so that its peak memory is its own: ticks per second, how much faster than real time,
the cost of a robot-tick (wall time / (ticks x N), in microseconds) and the process's peak RSS. The run is what a
study runs (`swarmsplit run --transport inproc --no-record`, the batched controllers), its summary kept.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

from swarmsplit.runtime.progress import progress as show_progress
from swarmsplit.runtime.typed_toml import ConfigError

# one run in a fresh interpreter: its rate and its peak memory, as one JSON line
_ONE = """
import json, resource, sys, time
from pathlib import Path
from swarmsplit.tools.experiment.launch import RunRequest, run
from swarmsplit.world.scenario import load_scenario
n, seconds, preset, out = int(sys.argv[1]), float(sys.argv[2]), sys.argv[3], Path(sys.argv[4])
req = RunRequest(load_scenario(None, {"run.robots": n, "run.duration_s": seconds}), preset, out, transport="inproc",
                 record=False, progress=False)
t0 = time.perf_counter()
s = run(req).summary
wall = time.perf_counter() - t0
rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
from swarmsplit.tools.studies.sweep import run_commit  # after the peak is read: the run's memory alone
print(json.dumps({"robots": n, "ticks": s.ticks, "completed": s.completed, "wall_s": wall, "loop_s": s.wall_s,
                  "ticks_per_s": s.ticks_per_s, "realtime_factor": s.realtime_factor, "path": s.inproc_path,
                  "us_per_robot_tick": 1e6 * s.wall_s / max(1, s.ticks * n), "peak_rss_mb": rss,
                  "commit": run_commit(s)}))
"""


def scale_bench(
    *, robots: list[int], seconds: float, preset: str, python: Path | None = None, progress: bool = True
) -> dict[str, Any]:
    """A row per N: one in-process run of `seconds` simulated, in its own interpreter (`python`'s install, for a
    baseline's code beside this one's: the script uses only what the batched in-process path has had throughout)."""
    exe = str(python) if python else sys.executable
    rows = []
    bar = show_progress(total=len(robots), unit="run", desc="scale", enabled=progress)
    with tempfile.TemporaryDirectory(prefix="swarmsplit-scale-") as tmp:
        for n in robots:
            r = subprocess.run(
                [exe, "-c", _ONE, str(n), str(seconds), preset, str(Path(tmp) / str(n))],
                capture_output=True,
                text=True,
            )
            if r.returncode != 0:
                raise ConfigError(f"--scale-robots {n}: the run failed: {r.stderr.strip().splitlines()[-1:]}")
            rows.append(json.loads(r.stdout.strip().splitlines()[-1]))
            bar.update(1)
    bar.close()
    return {"seconds": seconds, "preset": preset, "python": exe, "rows": rows}


def format_scale(res: dict[str, Any]) -> str:
    lines = [
        f"in-process runs of {res['seconds']:g} s simulated, preset {res['preset']}, the paper's density, "
        f"code {', '.join(sorted({r.get('commit') or '?' for r in res['rows']}))}",
        "",
        "| N | ticks | ticks/s | x real time | us per robot-tick | peak RSS (MB) | controllers |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in res["rows"]:
        lines.append(
            f"| {r['robots']} | {r['ticks']} | {r['ticks_per_s']:.1f} | {r['realtime_factor']:.2f} | "
            f"{r['us_per_robot_tick']:.1f} | {r['peak_rss_mb']:.0f} | {r['path']} |"
        )
    return "\n".join(lines)
