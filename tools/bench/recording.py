"""`swarmsplit bench --recording`: what the rerun recording costs a run, and how the web viewer copes with it.

For each N, in-process runs of the paper's scenario (the paper's density) alternate with and without the
recording, so that both see the same machine; the cost is 1 - (ticks/s recorded) / (ticks/s not recorded), the
medians over the repeats. The recording's size is reported per robot-tick (it should not grow with the run's
length or the swarm's size). With `viewer=True` the last recording is opened in the web viewer in headless
Chromium: seconds until it is drawn and still, and until a click on its timeline redraws it.
"""

from __future__ import annotations

import statistics
import tempfile
from pathlib import Path
from typing import Any

from swarmsplit.runtime.progress import progress as show_progress
from swarmsplit.runtime.typed_toml import ConfigError
from swarmsplit.tools.bench.system import square_for


def _one(n: int, seconds: float, preset: str, out: Path, record: bool, robot_view: str) -> dict[str, Any]:
    from swarmsplit.tools.experiment.launch import RunRequest, run
    from swarmsplit.world.scenario import load_scenario

    scenario = load_scenario(None, {"run.robots": n, "run.duration_s": seconds, "init.square_m": square_for(n)})
    req = RunRequest(
        scenario,
        preset,
        out,
        transport="inproc",
        record=record,
        progress=False,
        robot_view=robot_view,
        keep_trajectory=False,
    )
    summary = run(req).summary
    rrd = out / "run.rrd"
    return {
        "ticks": summary.ticks,
        "ticks_per_s": summary.ticks_per_s,
        "rrd_bytes": rrd.stat().st_size if record and rrd.exists() else 0,
    }


def recording_bench(
    *,
    robots: list[int],
    seconds: float,
    repeats: int,
    preset: str,
    robot_view: str = "auto",
    viewer: bool = False,
    keep: Path | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Rows of ticks/s with and without the recording at each N (medians of `repeats` alternating pairs), the
    recording's bytes, and (with `viewer`) the web viewer's load and click times on the last recording."""

    rows = []
    bar = show_progress(total=len(robots) * repeats * 2, desc="bench --recording", unit="run", enabled=progress)
    with tempfile.TemporaryDirectory(prefix="swarmsplit-bench-rec-") as tmp:
        for n in robots:
            rec, plain = [], []
            for r in range(repeats):
                for record in (True, False):
                    out = (keep or Path(tmp)) / f"n{n}-r{r}-{'rec' if record else 'plain'}"
                    (rec if record else plain).append(_one(n, seconds, preset, out, record, robot_view))
                    bar.update()
            with_rec = statistics.median(x["ticks_per_s"] for x in rec)
            without = statistics.median(x["ticks_per_s"] for x in plain)
            size = statistics.median(x["rrd_bytes"] for x in rec)
            row: dict[str, Any] = {
                "robots": n,
                "seconds": seconds,
                "ticks": rec[0]["ticks"],
                "repeats": repeats,
                "ticks_per_s_recorded": with_rec,
                "ticks_per_s_not_recorded": without,
                "cost": 1.0 - with_rec / without,
                "rrd_mb": size / 1e6,
                "bytes_per_robot_tick": size / (n * rec[0]["ticks"]),
            }
            if viewer:
                from swarmsplit.tools.review.viewer import time_viewer

                last = (keep or Path(tmp)) / f"n{n}-r{repeats - 1}-rec"
                timing = time_viewer(last / "run.rrd", last / "viewer.png", timeout_s=900.0)
                row |= {"viewer_loaded_s": timing.loaded_s, "viewer_click_s": timing.click_s}
            rows.append(row)
    bar.close()
    return {"kind": "recording", "preset": preset, "robot_view": robot_view, "rows": rows}


def viewer_bench(rrds: list[Path], *, timeout_s: float = 1800.0) -> dict[str, Any]:
    """The web viewer's load and click times on recordings already made (`bench --viewer-load RRD ...`)."""
    from swarmsplit.tools.review.viewer import time_viewer

    rows = []
    for rrd in rrds:
        if not rrd.is_file():
            raise ConfigError(f"--viewer-load {rrd}: no such recording")
        timing = time_viewer(rrd, rrd.with_suffix(".viewer.png"), timeout_s=timeout_s)
        rows.append(
            {
                "rrd": str(rrd),
                "rrd_mb": rrd.stat().st_size / 1e6,
                "viewer_loaded_s": timing.loaded_s,
                "viewer_click_s": timing.click_s,
                "screenshot": str(rrd.with_suffix(".viewer.png")),
            }
        )
    return {"kind": "viewer", "rows": rows}


def format_viewer(res: dict[str, Any]) -> str:
    lines = ["| recording | MB | viewer load s | click s |", "|---|---|---|---|"]
    for r in res["rows"]:
        cells = [("timed out" if r[k] is None else f"{r[k]:.1f}") for k in ("viewer_loaded_s", "viewer_click_s")]
        lines.append(f"| {r['rrd']} | {r['rrd_mb']:.0f} | {cells[0]} | {cells[1]} |")
    return "\n".join(lines)


def format_recording(res: dict[str, Any]) -> str:
    head = (
        "| N | sim s | ticks/s recorded | not recorded | cost | .rrd MB | bytes/robot-tick | viewer load s | click s |"
    )
    lines = [head, "|" + "---|" * 9]
    for r in res["rows"]:
        cells = [
            ("not run" if k not in r else "timed out" if r[k] is None else f"{r[k]:.1f}")
            for k in ("viewer_loaded_s", "viewer_click_s")
        ]
        lines.append(
            f"| {r['robots']} | {r['seconds']:g} | {r['ticks_per_s_recorded']:.1f}"
            f" | {r['ticks_per_s_not_recorded']:.1f}"
            f" | {100 * r['cost']:.0f} % | {r['rrd_mb']:.1f} | {r['bytes_per_robot_tick']:.0f}"
            f" | {cells[0]} | {cells[1]} |"
        )
    return "\n".join(lines)
