"""`swarmsplit bench --soak`: a long distributed run, its memory watched.

One realtime run of N robot processes on the zenoh bus (the paper's density), as long as asked in wall time,
with the resident memory (VmRSS) of the world (this process) and of every robot process sampled every
`every_s` seconds. Reported: ticks, missed commands and late replies (a realtime run that keeps up has none),
and each process's RSS growth from the first minute to the end (a leak shows as growth; the world fills its
history arrays at the start, so it should not grow either).
"""

from __future__ import annotations

import statistics
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from tools.bench import square_for


def rss_mb(pid: int | str = "self") -> float | None:
    """Resident memory of a process (MB), None once it is gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def children(pid: int) -> list[int]:
    """The direct children of a process (the robot processes of a run this process is the world of)."""
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1]) == pid:
                    out.append(int(entry.name))
            except (OSError, ValueError, IndexError):
                continue
    return out


class Sampler(threading.Thread):
    """Every `every_s`: (elapsed s, world RSS, {pid: RSS} of the robot processes)."""

    def __init__(self, every_s: float) -> None:
        super().__init__(daemon=True)
        import os

        self.pid = os.getpid()
        self.every_s = every_s
        self.samples: list[tuple[float, float, dict[int, float]]] = []
        self.stop = threading.Event()

    def run(self) -> None:
        t0 = time.monotonic()
        while not self.stop.wait(self.every_s):
            agents = {p: m for p in children(self.pid) if (m := rss_mb(p)) is not None}
            if agents:
                self.samples.append((time.monotonic() - t0, rss_mb() or 0.0, agents))


def growth(samples: list[tuple[float, float]], after_s: float) -> float | None:
    """RSS at the end over RSS at the first sample after `after_s`, minus one (None: too few samples)."""
    later = [m for t, m in samples if t >= after_s]
    if len(later) < 2 or later[0] <= 0:
        return None
    return later[-1] / later[0] - 1.0


def soak(*, robots: int, minutes: float, every_s: float = 10.0, preset: str = "calibrated",
         progress: bool = True) -> dict[str, Any]:  # fmt: skip
    """The soak run and its memory samples."""
    from tools.launch import RunRequest, run
    from world.scenario import load_scenario

    seconds = minutes * 60.0
    scenario = load_scenario(None, {"run.robots": robots, "run.duration_s": seconds,
                                    "init.square_m": square_for(robots), "stimulus.t_on": seconds / 3,
                                    "stimulus.t_off": seconds / 2})  # fmt: skip
    sampler = Sampler(every_s)
    with tempfile.TemporaryDirectory(prefix="swarmsplit-soak-") as tmp:
        sampler.start()
        try:
            result = run(RunRequest(scenario, preset, Path(tmp) / "run", mode="realtime", record=False,
                                    progress=progress, keep_trajectory=False))  # fmt: skip
        finally:
            sampler.stop.set()
            sampler.join()
    s = result.summary
    world = [(t, w) for t, w, _ in sampler.samples]
    pids = sorted({p for _, _, a in sampler.samples for p in a})
    per_agent = {p: [(t, a[p]) for t, _, a in sampler.samples if p in a] for p in pids}
    agent_growth = [g for p in pids if (g := growth(per_agent[p], 60.0)) is not None]
    return {
        "kind": "soak", "robots": robots, "minutes": minutes, "preset": preset, "completed": s["completed"],
        "ticks": s["ticks"], "missed_commands": s["missed_commands"], "late_replies": s.get("late_replies"),
        "watchdog_stops": s["watchdog_stops"], "tick_period_error_p99_ms": s.get("tick_period_error_p99_ms"),
        "tick_period_error_max_ms": s.get("tick_period_error_max_ms"),
        "world_rss_mb": [round(w, 1) for _, w in world], "sample_s": [round(t, 1) for t, _ in world],
        "world_growth_after_1_min": growth(world, 60.0),
        "agent_rss_mb_median": [round(statistics.median(a.values()), 1) for _, _, a in sampler.samples],
        "agent_rss_mb_max": max((m for _, _, a in sampler.samples for m in a.values()), default=None),
        "agent_growth_after_1_min_max": max(agent_growth, default=None),
        "agent_growth_after_1_min_median": statistics.median(agent_growth) if agent_growth else None,
        # each robot's RSS at its first sample after the first minute and at its last, and when it was first seen:
        # the one that grew most is the one to look at
        "agent_rss_after_1_min": {str(p): [next((m for t, m in per_agent[p] if t >= 60.0), None), per_agent[p][-1][1],
                                          per_agent[p][0][0]] for p in pids},
        "agents_sampled": len(pids),
    }  # fmt: skip


def format_soak(r: dict[str, Any]) -> str:
    def pct(v: float | None) -> str:
        return "-" if v is None else f"{100 * v:+.1f} %"

    rows = [
        ("robots x minutes", f"{r['robots']} x {r['minutes']:g} (realtime)"),
        ("ticks (completed)", f"{r['ticks']} ({r['completed']})"),
        ("missed commands / late replies / watchdog stops",
         f"{r['missed_commands']} / {r['late_replies']} / {r['watchdog_stops']}"),
        ("tick period error p99 / max (ms)",
         f"{r['tick_period_error_p99_ms'] or 0:.2f} / {r['tick_period_error_max_ms'] or 0:.2f}"),
        ("world RSS first / last sample (MB)",
         f"{r['world_rss_mb'][0]:.1f} / {r['world_rss_mb'][-1]:.1f}" if r["world_rss_mb"] else "-"),
        ("world RSS growth after the first minute", pct(r["world_growth_after_1_min"])),
        ("robot RSS median first / last sample (MB)",
         f"{r['agent_rss_mb_median'][0]:.1f} / {r['agent_rss_mb_median'][-1]:.1f}" if r["agent_rss_mb_median"]
         else "-"),
        ("robot RSS growth after the first minute, median / max", f"{pct(r['agent_growth_after_1_min_median'])} / "
         f"{pct(r['agent_growth_after_1_min_max'])} ({r['agents_sampled']} processes)"),
    ]  # fmt: skip
    return "\n".join(["| | |", "|---|---|", *(f"| {k} | {v} |" for k, v in rows)])
