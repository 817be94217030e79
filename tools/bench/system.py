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
import re
import statistics
import sys
import tempfile
import time
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from swarmsplit.agents.interface import controller_factory
from swarmsplit.agents.process import Agent, agent_id, spawn_agent
from swarmsplit.bus_schema.keys import Keys
from swarmsplit.bus_schema.messages import Payload, Tx
from swarmsplit.runtime.processes import stop
from swarmsplit.runtime.progress import progress as show_progress
from swarmsplit.runtime.typed_toml import output_dir
from swarmsplit.tools.experiment.placement import AGENT_EXIT_GRACE_S
from swarmsplit.world.bus import open_world_bus, wait_for_robots
from swarmsplit.world.links import InprocLink, LinkStats
from swarmsplit.world.loop import Lockstep, PhaseTimes
from swarmsplit.world.loop import run as run_world
from swarmsplit.world.scenario import load_scenario, paper_square
from swarmsplit.world.sim import World

CLK = os.sysconf("SC_CLK_TCK")


def square_for(n: int) -> float:
    """Side of the start square that keeps the paper's density (10 robots in 0.5 m x 0.5 m)."""
    return paper_square(n)


def scenario_for(n: int, ticks: int, seed: int = 0) -> Any:
    """The paper's scenario at N robots and its density, `ticks` long, with no stimulus (a flock that flocks)."""
    dt = load_scenario().run.dt
    return load_scenario(
        None,
        {
            "run.robots": n,
            "run.seed": seed,
            "init.square_m": square_for(n),
            "run.duration_s": ticks * dt,
            "stimulus.t_on": 1e6,
            "stimulus.t_off": 1e6,
            "lockstep.join_timeout_s": 120.0,
        },
    )


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK  # utime + stime


def _hwm_mb(pid: int | str = "self") -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def message_sizes(n: int, preset: str, ticks: int = 40) -> tuple[float, float]:
    """Mean Rx and Tx sizes (bytes) of a real run at N robots, measured in one process over its last 10 ticks."""
    world = World(scenario_for(n, ticks))
    make = controller_factory("pairing", preset)
    link = InprocLink({i: Agent(i, make(i)) for i in range(n)}, wire=True)
    last = ticks - 10
    marks: dict[str, LinkStats] = {}

    def mark(w: World) -> None:
        if w.tick == last:
            marks["start"] = LinkStats(rx_bytes=link.stats.rx_bytes, tx_bytes=link.stats.tx_bytes)

    run_world(world, link, Lockstep(1.0), observers=[mark])
    count = n * (ticks - last)
    return (
        (link.stats.rx_bytes - marks["start"].rx_bytes) / count,
        (link.stats.tx_bytes - marks["start"].tx_bytes) / count,
    )


class FloorWorld:
    """The world's place in the loop with no world: each tick is only its number, sent as an opaque message
    by `FloorCodec` to every robot; `missed` counts the replies that did not come."""

    def __init__(self, robots: int, ticks: int, dt: float) -> None:
        self.n, self.ticks, self.dt = robots, ticks, dt
        self.tick = 0
        self.missed = 0

    @property
    def done(self) -> bool:
        return self.tick >= self.ticks

    def sense_batch(self) -> int:
        return self.tick

    def step(self, replies: dict[int, Any]) -> None:
        self.missed += self.n - len(replies)
        self.tick += 1


class FloorCodec:
    """Opaque messages of a real run's Rx size, tagged with the tick; a reply counts if it carries the tag."""

    def __init__(self, robots: int, rx_bytes: int) -> None:
        self.robots = robots
        self._pad = bytes(max(0, rx_bytes - 8))

    def encode(self, tick: int) -> dict[int, bytes]:
        msg = tick.to_bytes(8, "little") + self._pad
        return dict.fromkeys(range(self.robots), msg)

    def accept(self, data: bytes, key_id: int, tick: int, stats: LinkStats) -> bool | None:
        if int.from_bytes(data[:8], "little") != tick:
            stats.late += 1
            return None
        return True


def bench_one(
    n: int,
    *,
    ticks: int,
    warmup: int,
    preset: str,
    floor_sizes: tuple[int, int] | None,
    zenoh_config: str | None = None,
) -> dict[str, Any]:
    """One measurement: the system (floor_sizes None) or the bare-bus floor with those message sizes, on a
    world bus as `swarmsplit run` opens it (router, credentials and access control), every session with
    `zenoh_config` when given."""
    run_id = uuid.uuid4().hex[:12]
    codec = FloorCodec(n, floor_sizes[0]) if floor_sizes else None
    wb = open_world_bus(Keys(run_id), n, codec=codec, zenoh_config=zenoh_config)
    conf = ["--zenoh-config", zenoh_config] if zenoh_config else []
    procs: list[Any] = []
    marks: dict[str, Any] = {}
    try:
        with tempfile.TemporaryFile() as log:
            extra: dict[str, Any] = {"extra": conf}
            if floor_sizes:
                extra = {
                    "module": "swarmsplit.tools.bench.echo_robot",
                    "extra": ["--reply-bytes", str(floor_sizes[1]), *conf],
                }
            t_spawn = time.perf_counter()
            procs = [
                spawn_agent(
                    i,
                    run_id=run_id,
                    preset=preset,
                    endpoint=wb.endpoint,
                    log=log,
                    credentials=wb.robot_credentials(i),
                    **extra,
                )
                for i in range(n)
            ]
            wait_for_robots(wb.link, 120.0)
            marks["up"] = time.perf_counter() - t_spawn
            dt = load_scenario().run.dt
            world: Any = FloorWorld(n, warmup + ticks, dt) if floor_sizes else World(scenario_for(n, warmup + ticks))

            def mark(w: Any) -> None:
                if w.tick == warmup:  # after the warm-up's ticks (an observer sees each tick once it is done)
                    marks["start"] = (
                        time.perf_counter(),
                        time.process_time(),
                        sum(_cpu_s(p.pid) for p in procs),
                        _missed(w),
                    )

            if warmup == 0:  # no warm-up: measured from the first tick
                mark(world)

            run_world(
                world,
                wb.link,
                Lockstep(1.0 if floor_sizes else world.scenario.lockstep.reply_timeout_s),
                observers=[mark],
            )
            marks["end"] = (time.perf_counter(), time.process_time(), sum(_cpu_s(p.pid) for p in procs), _missed(world))
            agent_rss = [_hwm_mb(p.pid) for p in procs]
            world_rss = _hwm_mb()
            wb.link.announce_end("bench done")
            stop(procs, grace_s=AGENT_EXIT_GRACE_S)  # each robot says, as it exits, where its CPU went
            log.seek(0)
            own_us = own_path_us(log.read().decode(errors="replace"))
            if os.environ.get("SWARMSPLIT_BENCH_LOG"):
                log.seek(0)
                with open(os.environ["SWARMSPLIT_BENCH_LOG"], "ab") as keep:
                    keep.write(log.read())
    finally:
        stop(procs, grace_s=AGENT_EXIT_GRACE_S)
        wb.close()
    (w0, c0, a0, m0), (w1, c1, a1, m1) = marks["start"], marks["end"]
    wall = w1 - w0
    return {
        "robots": n,
        "ticks": ticks,
        "tick_ms": 1000 * wall / ticks,
        "ticks_per_s": ticks / wall,
        "realtime_factor": ticks * dt / wall,
        "world_cpu_ms_per_tick": 1000 * (c1 - c0) / ticks,
        "agents_cpu_ms_per_tick": 1000 * (a1 - a0) / ticks,
        "world_peak_rss_mb": world_rss,
        "agent_peak_rss_mb_median": statistics.median(agent_rss),
        "agent_peak_rss_mb_max": max(agent_rss),
        "missed": m1 - m0,
        "agent_ids": sorted(agent_id(p) for p in procs),
        # the robot's own path (decode, check, step, encode), the median over its robots (None for the floor)
        "agent_own_path_us_per_tick": statistics.median(own_us) if own_us and not floor_sizes else None,
        # from the first robot's spawn to the last one's joining the bus: N robots' start-up on these cores
        "robots_up_s": marks["up"],
    }


_OWN_PATH = re.compile(r"^agent \d+: CPU .* over \d+ ticks: (\d+) us a tick decoding, stepping and encoding", re.M)


def own_path_us(log: str) -> list[float]:
    """Each robot's CPU a tick in its own path, from the line it writes as it exits (agents/process.py:
    Agent.cpu_report): what is left of its CPU is zenoh's threads and the publishing."""
    return [float(m) for m in _OWN_PATH.findall(log)]


def _missed(world: Any) -> int:
    return world.missed if isinstance(world, FloorWorld) else world.counters.missed_commands


_BEARINGS12 = tuple((k, 0.5 * k - 3.0) for k in range(12))


def moving_replies(n: int, tick: int) -> dict[int, Tx]:
    """Every robot's reply for `tick` in the world-alone measurements: a slow left curve, a payload of its own."""
    return {
        r: Tx(
            robot_id=r,
            tick=tick,
            wheel_left_rpm=20.0,
            wheel_right_rpm=24.0,
            payload=Payload(c=0.1, w=0.2, a=(0.9, 0.1), bearings=_BEARINGS12, partner=-1),
        )
        for r in range(n)
    }


def world_scaling(n: int, *, ticks: int = 30, warmup: int = 5) -> dict[str, Any]:
    """Per-tick cost of the world alone for N robots that move and broadcast: every robot answers each
    tick with a wheel command (a slow left curve) and a payload of its own with 12 bearings, built
    before the clock starts, so that the world does a real tick's work (new poses, new payloads)."""
    t = timed_world_ticks(n, ticks=ticks, warmup=warmup)
    return {
        "robots": n,
        "packets_per_tick": statistics.fmean(t.packets),
        "emulation_ms_per_tick": 1000 * statistics.median(a + b for a, b in zip(t.sense, t.step, strict=True)),
        "encode_ms_per_tick": 1000 * statistics.median(t.encode),
    }


class ReplayLink:
    """The robots of the world-alone measurements: every Rx is encoded as a wire transport would (timed),
    and every robot answers with `moving_replies`, built before the clock starts."""

    def __init__(self, n: int, ticks: int) -> None:
        self.stats = LinkStats()
        self.events: list[dict[str, Any]] = []
        self._replies = [moving_replies(n, k) for k in range(ticks)]
        self.encode: list[float] = []
        self.packets: list[int] = []

    def exchange(self, tick: int, rx: Any, timeout_s: float) -> dict[int, Tx]:
        t0 = time.perf_counter()
        rx.encode()
        self.encode.append(time.perf_counter() - t0)
        self.packets.append(len(rx.packets))
        return self._replies[tick]

    def close(self, reason: str = "") -> None:
        pass


@dataclass(slots=True)
class WorldTicks:
    """Wall times (s) of the world's phases over the measured ticks, and the packets of each tick."""

    sense: list[float]
    step: list[float]
    encode: list[float]
    packets: list[int]


def timed_world_ticks(n: int, *, ticks: int, warmup: int) -> WorldTicks:
    """`World.sense_batch`, `World.step` and `RxBatch.encode` over `ticks` ticks of a moving flock of N robots
    after `warmup` ticks, through the world loop."""
    dt = load_scenario().run.dt
    world = World(
        load_scenario(None, {"run.robots": n, "init.square_m": square_for(n), "run.duration_s": (ticks + warmup) * dt})
    )
    link, phases = ReplayLink(n, ticks + warmup), PhaseTimes()
    run_world(world, link, Lockstep(1.0), phases=phases)
    cut = slice(warmup, None)
    return WorldTicks(phases.sense[cut], phases.step[cut], link.encode[cut], link.packets[cut])


def run_bench(
    *,
    robots: list[int],
    ticks: int,
    warmup: int,
    repeats: int,
    scaling: list[int],
    preset: str,
    zenoh_config: str | None = None,
    progress: bool = True,
) -> dict[str, Any]:

    total = len(robots) * repeats * 2 + len(scaling)
    bar = show_progress(total=total, unit="step", desc="bench", enabled=progress)
    system_rows, floor_rows = [], []
    for n in robots:
        rx_b, tx_b = message_sizes(n, preset)
        sys_runs, floor_runs, alone_ms = [], [], []
        for _ in range(repeats):
            sys_runs.append(
                bench_one(n, ticks=ticks, warmup=warmup, preset=preset, floor_sizes=None, zenoh_config=zenoh_config)
            )
            bar.update(1)
            floor_runs.append(
                bench_one(
                    n,
                    ticks=ticks,
                    warmup=warmup,
                    preset=preset,
                    floor_sizes=(int(rx_b), int(tx_b)),
                    zenoh_config=zenoh_config,
                )
            )
            w = world_scaling(n)  # the world's own work at this N, measured beside the runs it bounds
            alone_ms.append(w["emulation_ms_per_tick"] + w["encode_ms_per_tick"])
            bar.update(1)
        system_rows.append(
            _median_row(sys_runs)
            | {"rx_bytes": rx_b, "tx_bytes": tx_b, "repeats": repeats, "world_alone_ms": statistics.median(alone_ms)}
        )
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
        s["floor_plus_world_realtime_factor"] = 1000 * load_scenario().run.dt / s["floor_plus_world_ms"]
    return {
        "machine": {"cpus": len(os.sched_getaffinity(0)), "python": sys.version.split()[0], "platform": sys.platform},
        "preset": preset,
        "ticks": ticks,
        "warmup": warmup,
        "zenoh_config": {"path": zenoh_config, "text": Path(zenoh_config).read_text()} if zenoh_config else None,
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


def _us(v: float | None) -> str:
    return "" if v is None else f"{v:.0f}"


def _s(v: float | None) -> str:
    return "" if v is None else f"{v:.2f}"


def format_report(res: dict[str, Any]) -> str:
    lines = [
        "| N | ticks/s | x real time | tick (ms) | floor tick (ms) | ratio to floor | floor + world alone (ms) "
        "| x real time at that | world CPU (ms/tick) | agents CPU (ms/tick) | a robot's own path (us/tick) "
        "| world RSS (MB) | agent RSS (MB) | all robots up (s) | missed |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    if (res.get("zenoh_config") or {}).get("path"):
        lines.insert(0, f"zenoh configuration: {res['zenoh_config']['path']}\n")
    for s in res["system"]:
        lines.append(
            f"| {s['robots']} | {s['ticks_per_s']:.0f} | {s['realtime_factor']:.1f} | {s['tick_ms']:.2f} | "
            f"{s['floor_tick_ms']:.2f} | {s['ratio_to_floor']:.2f} | {s['floor_plus_world_ms']:.2f} | "
            f"{s['floor_plus_world_realtime_factor']:.1f} | {s['world_cpu_ms_per_tick']:.2f} | "
            f"{s['agents_cpu_ms_per_tick']:.2f} | {_us(s.get('agent_own_path_us_per_tick'))} | "
            f"{s['world_peak_rss_mb']:.0f} | {s['agent_peak_rss_mb_max']:.0f} | {_s(s.get('robots_up_s'))} | "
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
    output_dir(path.parent, flag="--out")
    path.write_text(json.dumps(res, indent=2) + "\n")
