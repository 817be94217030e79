"""`swarmsplit bench`: how fast the distributed run is, how close to the bare bus, how the world scales.

- system: the world and N agent processes on a loopback zenoh bus in lockstep, no recording;
  ticks per second, times real time, CPU per tick (world process, all agents), peak RSS.
- floor: the same processes and message sizes with the controller and the world work removed
  (agents answer opaque messages at once): one world -> agents -> world exchange per tick.
- floor + world alone: the floor's tick plus the world's own work at that N (measured beside each
  repetition), the tick the system would reach if the agents' work cost nothing: the world's work
  falls between one tick's last reply and the next tick's first Rx, in series with the exchange;
- world scaling: the world's per-tick cost (R&B emulation, channel, Rx building; and the encoding) for
  N robots in one process, at the paper's density.
"""

from __future__ import annotations

import json
import os
import shutil
import statistics
import sys
import tempfile
import time
import uuid
from pathlib import Path
from typing import Any

import numpy as np

from agents.config import load_preset
from agents.controller import Controller
from agents.process import Agent
from bus_schema.keys import Keys
from bus_schema.messages import Payload, Tx, encode
from bus_schema.security import credentials_path, robot_user, secure_world
from bus_schema.zenoh_config import free_tcp_port, make_config
from tools.launch import _agent_id, spawn_agent, stop_processes
from world.links import FloorLink, InprocLink, ZenohWorldLink
from world.lockstep import run_lockstep
from world.scenario import load_scenario
from world.sim import World

CLK = os.sysconf("SC_CLK_TCK")
PAPER_DENSITY_SQUARE = 0.5  # m, for 10 robots
DT_S = 0.064  # s, the control period of every scenario the bench runs (the paper's)


def square_for(n: int) -> float:
    """Side of the start square that keeps the paper's density (10 robots in 0.5 m x 0.5 m)."""
    return PAPER_DENSITY_SQUARE * float(np.sqrt(n / 10))


def scenario_for(n: int, ticks: int, seed: int = 0) -> Any:
    return load_scenario(
        None,
        {"run.robots": n, "run.seed": seed, "init.square_m": square_for(n), "run.duration_s": ticks * DT_S,
         "stimulus.t_on": 1e6, "stimulus.t_off": 1e6, "lockstep.join_timeout_s": 120.0},
    )  # fmt: skip


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK  # utime + stime


def _hwm_mb(pid: int | str = "self") -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def message_sizes(n: int, preset: str, ticks: int = 40) -> tuple[float, float]:
    """Mean Rx and Tx sizes (bytes) of a real run at N robots, measured in one process."""
    world = World(scenario_for(n, ticks))
    cfg = load_preset(preset)
    agents = {i: Agent(i, Controller(i, cfg)) for i in range(n)}
    link = InprocLink(agents)
    rx_sizes, tx_sizes = [], []
    while not world.done:
        rx = world.sense_batch()
        rx_sizes.extend(len(b) for b in rx.encode().values())
        replies = link.exchange(world.tick, rx, 1.0)
        tx_sizes.extend(len(encode(tx)) for tx in replies.values())
        world.step(replies)
    return statistics.fmean(rx_sizes[-n * 10 :]), statistics.fmean(tx_sizes[-n * 10 :])


def bench_one(n: int, *, ticks: int, warmup: int, preset: str, floor_sizes: tuple[int, int] | None) -> dict[str, Any]:
    """One measurement: the system (floor_sizes None) or the bare-bus floor with those message sizes."""
    import zenoh

    run_id = uuid.uuid4().hex[:12]
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    conf = make_config(mode="router", listen=[endpoint])
    cred_dir = Path(tempfile.mkdtemp(prefix="swarmsplit-bench-"))  # as `swarmsplit run`: credentials and ACL on
    secure_world(conf, keys=Keys(run_id), robots=n, directory=cred_dir)
    session = zenoh.open(conf)
    procs: list[Any] = []
    try:
        keys = Keys(run_id)
        link: Any = FloorLink(session, keys, n) if floor_sizes else ZenohWorldLink(session, keys, n)
        inner = link.inner if floor_sizes else link
        with open(os.environ.get("SWARMSPLIT_BENCH_LOG", os.devnull), "ab") as log:
            echo = floor_sizes[1] if floor_sizes else 0
            procs = [spawn_agent(i, run_id=run_id, preset=preset, endpoint=endpoint, log=log, echo_bytes=echo,
                                 credentials=credentials_path(cred_dir, robot_user(i)))
                     for i in range(n)]  # fmt: skip
            missing = inner.wait_for_robots(120.0)
            if missing:
                raise RuntimeError(f"bench: robots {missing} did not join")
            marks: dict[str, Any] = {}

            def mark(name: str) -> None:
                marks[name] = (time.perf_counter(), time.process_time(), sum(_cpu_s(p.pid) for p in procs))

            if floor_sizes:
                answered = 0
                for k in range(warmup + ticks):
                    if k == warmup:
                        mark("start")
                    got = link.exchange_opaque(k, floor_sizes[0], 1.0)
                    answered += got if k >= warmup else 0
                mark("end")
                missed = n * ticks - answered
            else:
                world = World(scenario_for(n, warmup + ticks))

                def on_tick(w: World) -> None:
                    if w.tick == warmup:
                        mark("start")

                run_lockstep(world, link, on_tick=on_tick)
                mark("end")
                missed = world.counters.missed_commands
            agent_rss = [_hwm_mb(p.pid) for p in procs]
            world_rss = _hwm_mb()
            inner.announce_end("bench done")
    finally:
        stop_processes(procs)
        try:
            (link.inner if floor_sizes else link).close()
        except Exception:
            pass
        session.close()
        shutil.rmtree(cred_dir, ignore_errors=True)
    (w0, c0, a0), (w1, c1, a1) = marks["start"], marks["end"]
    wall = w1 - w0
    return {
        "robots": n,
        "ticks": ticks,
        "tick_ms": 1000 * wall / ticks,
        "ticks_per_s": ticks / wall,
        "realtime_factor": ticks * DT_S / wall,
        "world_cpu_ms_per_tick": 1000 * (c1 - c0) / ticks,
        "agents_cpu_ms_per_tick": 1000 * (a1 - a0) / ticks,
        "world_peak_rss_mb": world_rss,
        "agent_peak_rss_mb_median": statistics.median(agent_rss),
        "agent_peak_rss_mb_max": max(agent_rss),
        "missed": missed,
        "agent_ids": sorted(_agent_id(p) for p in procs),
    }


_BEARINGS12 = tuple((k, 0.5 * k - 3.0) for k in range(12))


def moving_replies(n: int, tick: int) -> dict[int, Tx]:
    """Every robot's reply for `tick` in the world-alone measurements: a slow left curve, a payload of its own."""
    return {r: Tx(robot_id=r, tick=tick, wheel_left_rpm=20.0, wheel_right_rpm=24.0,
                  payload=Payload(c=0.1, w=0.2, a=(0.9, 0.1), bearings=_BEARINGS12, partner=-1))
            for r in range(n)}  # fmt: skip


def world_scaling(n: int, *, ticks: int = 30, warmup: int = 5) -> dict[str, Any]:
    """Per-tick cost of the world alone for N robots that move and broadcast: every robot answers each
    tick with a wheel command (a slow left curve) and a payload of its own with 12 bearings, built
    before the clock starts, so that the world does a real tick's work (new poses, new payloads)."""
    sense, step, enc, pk = timed_world_ticks(n, ticks=ticks, warmup=warmup)
    return {
        "robots": n,
        "packets_per_tick": statistics.fmean(pk),
        "emulation_ms_per_tick": 1000 * statistics.median(a + b for a, b in zip(sense, step, strict=True)),
        "encode_ms_per_tick": 1000 * statistics.median(enc),
    }


def timed_world_ticks(n: int, *, ticks: int, warmup: int) -> tuple[list[float], list[float], list[float], list[int]]:
    """Wall times (s) of `sense_batch`, `step` and `RxBatch.encode` over `ticks` ticks of a moving flock of N
    robots after `warmup` ticks, and the packets of each tick."""
    sc = load_scenario(
        None,
        {"run.robots": n, "init.square_m": square_for(n), "run.duration_s": (ticks + warmup + 1) * DT_S},
    )  # fmt: skip
    world = World(sc)
    sense, step, enc, pk = [], [], [], []
    for k in range(warmup + ticks):
        replies = moving_replies(n, k)
        t0 = time.perf_counter()
        rx = world.sense_batch()
        t1 = time.perf_counter()
        world.step(replies)
        t2 = time.perf_counter()
        rx.encode()
        t3 = time.perf_counter()
        if k >= warmup:
            sense.append(t1 - t0)
            step.append(t2 - t1)
            enc.append(t3 - t2)
            pk.append(len(rx.packets))
    return sense, step, enc, pk


def run_bench(*, robots: list[int], ticks: int, warmup: int, repeats: int, scaling: list[int], preset: str,
              progress: bool = True) -> dict[str, Any]:  # fmt: skip
    from tqdm import tqdm

    total = len(robots) * repeats * 2 + len(scaling)
    bar = tqdm(total=total, unit="step", desc="bench", file=sys.stderr, disable=not progress, dynamic_ncols=True)
    system_rows, floor_rows = [], []
    for n in robots:
        rx_b, tx_b = message_sizes(n, preset)
        sys_runs, floor_runs, alone_ms = [], [], []
        for _ in range(repeats):
            sys_runs.append(bench_one(n, ticks=ticks, warmup=warmup, preset=preset, floor_sizes=None))
            bar.update(1)
            floor_runs.append(bench_one(n, ticks=ticks, warmup=warmup, preset=preset,
                                        floor_sizes=(int(rx_b), int(tx_b))))  # fmt: skip
            w = world_scaling(n)  # the world's own work at this N, measured beside the runs it bounds
            alone_ms.append(w["emulation_ms_per_tick"] + w["encode_ms_per_tick"])
            bar.update(1)
        system_rows.append(_median_row(sys_runs) | {"rx_bytes": rx_b, "tx_bytes": tx_b, "repeats": repeats,
                                                    "world_alone_ms": statistics.median(alone_ms)})  # fmt: skip
        floor_rows.append(_median_row(floor_runs) | {"rx_bytes": rx_b, "tx_bytes": tx_b, "repeats": repeats})
    scale_rows = []
    for n in scaling:
        scale_rows.append(world_scaling(n))
        bar.update(1)
    bar.close()
    for s, f in zip(system_rows, floor_rows, strict=True):
        s["floor_tick_ms"] = f["tick_ms"]
        s["ratio_to_floor"] = s["tick_ms"] / f["tick_ms"]
        # the world's work happens between the last reply of one tick and the first Rx of the next, in series
        # with the exchange: even agents that cost nothing would leave a tick of the floor plus the world's work
        s["floor_plus_world_ms"] = f["tick_ms"] + s["world_alone_ms"]
        s["floor_plus_world_realtime_factor"] = 1000 * DT_S / s["floor_plus_world_ms"]
    return {
        "machine": {"cpus": len(os.sched_getaffinity(0)), "python": sys.version.split()[0], "platform": sys.platform},
        "preset": preset,
        "ticks": ticks,
        "warmup": warmup,
        "system": system_rows,
        "floor": floor_rows,
        "world_scaling": scale_rows,
    }


def _median_row(rows: list[dict[str, Any]]) -> dict[str, Any]:
    out = dict(rows[0])
    for k, v in rows[0].items():
        if isinstance(v, float):
            out[k] = statistics.median(r[k] for r in rows)
        elif isinstance(v, int) and not isinstance(v, bool):
            out[k] = statistics.median_low(r[k] for r in rows)  # counts stay integers with an even number of runs
    return out


def format_report(res: dict[str, Any]) -> str:
    lines = [
        "| N | ticks/s | x real time | tick (ms) | floor tick (ms) | ratio to floor | floor + world alone (ms) "
        "| x real time at that | world CPU (ms/tick) | agents CPU (ms/tick) | world RSS (MB) | agent RSS (MB) "
        "| missed |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for s in res["system"]:
        lines.append(
            f"| {s['robots']} | {s['ticks_per_s']:.0f} | {s['realtime_factor']:.1f} | {s['tick_ms']:.2f} | "
            f"{s['floor_tick_ms']:.2f} | {s['ratio_to_floor']:.2f} | {s['floor_plus_world_ms']:.2f} | "
            f"{s['floor_plus_world_realtime_factor']:.1f} | {s['world_cpu_ms_per_tick']:.2f} | "
            f"{s['agents_cpu_ms_per_tick']:.2f} | {s['world_peak_rss_mb']:.0f} | {s['agent_peak_rss_mb_max']:.0f} | "
            f"{s['missed']} |"
        )
    lines += ["", "| N (world alone) | packets/tick | emulation (ms/tick) | encoding (ms/tick) |", "|---|---|---|---|"]
    for w in res["world_scaling"]:
        lines.append(
            f"| {w['robots']} | {w['packets_per_tick']:.0f} | {w['emulation_ms_per_tick']:.2f} | "
            f"{w['encode_ms_per_tick']:.2f} |"
        )
    return "\n".join(lines)


def save(res: dict[str, Any], path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(res, indent=2) + "\n")
