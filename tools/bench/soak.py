"""`swarmsplit bench --soak`: a long distributed run, its memory watched.

One realtime run of N robot processes on the zenoh bus (the paper's density), as long as asked in wall time,
with the memory of the world (this process) and of every robot process sampled every `every_s` seconds: the
resident set (RSS) and the anonymous memory in it (`Anonymous` of /proc/PID/smaps_rollup: the heap, malloc's
arenas and the stacks, what the process allocated, whoever else maps a page of it after a fork). Reported:
ticks, missed commands and late replies (a realtime run that keeps up has none), and each process's growth
from the first minute to the end in both. A leak shows in anonymous memory. RSS also counts the pages of
files and shared segments a process maps: a robot that receives its first message over zenoh's size
threshold for shared memory maps the sender's segment (a file in /dev/shm) and its RSS steps up by the pages
it touches there, which are not its allocation; the private-pages count (Private_Clean + Private_Dirty) moves
too, as those pages go from private to shared when another process touches them, so it is not reported.
The world fills its history arrays at the start, so it should not grow either.
"""

from __future__ import annotations

import statistics
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from swarmsplit.agents.config import DEFAULT_PRESET
from swarmsplit.tools.bench.system import square_for


def memory_mb(pid: int | str = "self") -> tuple[float, float] | None:
    """(resident, anonymous) memory of a process in MB, None once it is gone: Rss and Anonymous of
    /proc/PID/smaps_rollup (anonymous: what it allocated, not the files and shared segments it maps)."""
    try:
        fields = {}
        for line in Path(f"/proc/{pid}/smaps_rollup").read_text().splitlines()[1:]:
            key, _, rest = line.partition(":")
            fields[key] = int(rest.split()[0])
    except (OSError, ValueError, IndexError):
        return None
    if "Rss" not in fields:
        return None
    return fields["Rss"] / 1024.0, fields.get("Anonymous", 0) / 1024.0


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


Memory = tuple[float, float]  # (resident, anonymous) MB
KINDS = (("rss", "RSS"), ("anon", "anonymous memory"))  # the two parts of a Memory, as the report names them


class Sampler(threading.Thread):
    """Every `every_s`: (elapsed s, the world's memory, {pid: memory} of the robot processes)."""

    def __init__(self, every_s: float) -> None:
        super().__init__(daemon=True)
        import os

        self.pid = os.getpid()
        self.every_s = every_s
        self.samples: list[tuple[float, Memory, dict[int, Memory]]] = []
        self.stop = threading.Event()

    def run(self) -> None:
        t0 = time.monotonic()
        while not self.stop.wait(self.every_s):
            agents = {p: m for p in children(self.pid) if (m := memory_mb(p)) is not None}
            if agents:
                self.samples.append((time.monotonic() - t0, memory_mb() or (0.0, 0.0), agents))


def growth(samples: list[tuple[float, float]], after_s: float) -> float | None:
    """Memory at the end over memory at the first sample after `after_s`, minus one (None: too few samples)."""
    later = [m for t, m in samples if t >= after_s]
    if len(later) < 2 or later[0] <= 0:
        return None
    return later[-1] / later[0] - 1.0


def soak(
    *, robots: int, minutes: float, every_s: float = 10.0, preset: str = DEFAULT_PRESET, progress: bool = True
) -> dict[str, Any]:
    """The soak run and its memory samples."""
    from swarmsplit.tools.experiment.launch import RunRequest, run
    from swarmsplit.world.scenario import load_scenario

    seconds = minutes * 60.0
    scenario = load_scenario(
        None,
        {
            "run.robots": robots,
            "run.duration_s": seconds,
            "init.square_m": square_for(robots),
            "stimulus.t_on": seconds / 3,
            "stimulus.t_off": seconds / 2,
        },
    )
    sampler = Sampler(every_s)
    with tempfile.TemporaryDirectory(prefix="swarmsplit-soak-") as tmp:
        sampler.start()
        try:
            result = run(
                RunRequest(
                    scenario,
                    preset,
                    Path(tmp) / "run",
                    mode="realtime",
                    record=False,
                    progress=progress,
                    keep_trajectory=False,
                )
            )
        finally:
            sampler.stop.set()
            sampler.join()
    s = result.summary
    pids = sorted({p for _, _, a in sampler.samples for p in a})
    out: dict[str, Any] = {
        "kind": "soak",
        "robots": robots,
        "minutes": minutes,
        "preset": preset,
        "completed": s.completed,
        "ticks": s.ticks,
        "missed_commands": s.missed_commands,
        "late_replies": s.late_replies,
        "watchdog_stops": s.watchdog_stops,
        "tick_period_error_p99_ms": s.tick_period_error_p99_ms,
        "tick_period_error_max_ms": s.tick_period_error_max_ms,
        "sample_s": [round(t, 1) for t, _, _ in sampler.samples],
        "agents_sampled": len(pids),
    }
    for k, (kind, _) in enumerate(KINDS):  # the same report for the resident set and its anonymous part
        world = [(t, w[k]) for t, w, _ in sampler.samples]
        per_agent = {p: [(t, a[p][k]) for t, _, a in sampler.samples if p in a] for p in pids}
        agent_growth = [g for p in pids if (g := growth(per_agent[p], 60.0)) is not None]
        out |= {
            f"world_{kind}_mb": [round(w, 1) for _, w in world],
            f"world_{kind}_growth_after_1_min": growth(world, 60.0),
            f"agent_{kind}_mb_median": [
                round(statistics.median(m[k] for m in a.values()), 1) for _, _, a in sampler.samples
            ],
            f"agent_{kind}_mb_max": max((m[k] for _, _, a in sampler.samples for m in a.values()), default=None),
            f"agent_{kind}_growth_after_1_min_max": max(agent_growth, default=None),
            f"agent_{kind}_growth_after_1_min_median": statistics.median(agent_growth) if agent_growth else None,
            # each robot's memory at its first sample after the first minute and at its last, and when it was
            # first seen: the one that grew most is the one to look at
            f"agent_{kind}_after_1_min": {
                str(p): [next((m for t, m in per_agent[p] if t >= 60.0), None), per_agent[p][-1][1], per_agent[p][0][0]]
                for p in pids
            },
        }
    return out


def format_soak(r: dict[str, Any]) -> str:
    def pct(v: float | None) -> str:
        return "-" if v is None else f"{100 * v:+.1f} %"

    rows = [
        ("robots x minutes", f"{r['robots']} x {r['minutes']:g} (realtime)"),
        ("ticks (completed)", f"{r['ticks']} ({r['completed']})"),
        (
            "missed commands / late replies / watchdog stops",
            f"{r['missed_commands']} / {r['late_replies']} / {r['watchdog_stops']}",
        ),
        (
            "tick period error p99 / max (ms)",
            f"{r['tick_period_error_p99_ms'] or 0:.2f} / {r['tick_period_error_max_ms'] or 0:.2f}",
        ),
        *(
            (
                f"world {name} first / last sample (MB)",
                f"{r[f'world_{kind}_mb'][0]:.1f} / {r[f'world_{kind}_mb'][-1]:.1f}" if r[f"world_{kind}_mb"] else "-",
            )
            for kind, name in KINDS
        ),
        *(
            (f"world {name} growth after the first minute", pct(r[f"world_{kind}_growth_after_1_min"]))
            for kind, name in KINDS
        ),
        *(
            (
                f"robot {name} median first / last sample (MB)",
                f"{r[f'agent_{kind}_mb_median'][0]:.1f} / {r[f'agent_{kind}_mb_median'][-1]:.1f}"
                if r[f"agent_{kind}_mb_median"]
                else "-",
            )
            for kind, name in KINDS
        ),
        *(
            (
                f"robot {name} growth after the first minute, median / max",
                f"{pct(r[f'agent_{kind}_growth_after_1_min_median'])} / "
                f"{pct(r[f'agent_{kind}_growth_after_1_min_max'])} ({r['agents_sampled']} processes)",
            )
            for kind, name in KINDS
        ),
    ]
    return "\n".join(["| | |", "|---|---|", *(f"| {k} | {v} |" for k, v in rows)])
