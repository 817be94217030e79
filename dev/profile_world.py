"""Developer tool (not installed with the package): where the world's time goes at large N, and where an
agent's time goes per tick.

python dev/profile_world.py --robots 1000 --ticks 10
python dev/profile_world.py --robots 1000 --ticks 20 --breakdown
python dev/profile_world.py --agent --ticks 300
python dev/profile_world.py --agent --robots 50 --ticks 200
python dev/profile_world.py --agent --breakdown --ticks 200
python dev/profile_world.py --agent-wakeup 3 --robots 50 --ticks 600
python dev/profile_world.py --perf --robots 10 --seconds 8     # needs Linux perf, run as root
python dev/profile_world.py --study --robots 10                # where a study's in-process run spends its tick
"""

from __future__ import annotations

import argparse
import cProfile
import io
import os
import pstats
from typing import Any


def profile_world(n: int, ticks: int) -> str:
    """cProfile of whole world ticks (sense, encode, step) for a moving flock of N robots, as in `bench`."""
    from swarmsplit.tools.bench.system import ReplayLink, square_for
    from swarmsplit.world.loop import Lockstep, run
    from swarmsplit.world.scenario import load_scenario
    from swarmsplit.world.sim import World

    dt = load_scenario().run.dt
    world = World(load_scenario(None, {"run.robots": n, "init.square_m": square_for(n), "run.duration_s": ticks * dt}))
    link = ReplayLink(n, ticks)
    return _run(lambda: run(world, link, Lockstep(1.0)))


def world_breakdown(n: int, ticks: int) -> str:
    """Median wall time of each part of a world tick at N robots, without a profiler's overhead."""
    import statistics
    import time

    import numpy as np

    from swarmsplit.tools.bench.system import ReplayLink, square_for, timed_world_ticks
    from swarmsplit.world.draws import Draws
    from swarmsplit.world.kinematics import close_pairs, resolve_contacts
    from swarmsplit.world.loop import Lockstep, run
    from swarmsplit.world.rab import measure
    from swarmsplit.world.scenario import load_scenario
    from swarmsplit.world.sim import World

    # a snapshot of the flock after 5 ticks, for the parts timed on their own
    dt = load_scenario().run.dt
    world = World(load_scenario(None, {"run.robots": n, "init.square_m": square_for(n), "run.duration_s": 5 * dt}))
    run(world, ReplayLink(n, 5), Lockstep(1.0))
    xy = world.pose[:, :2].copy()
    i, j = close_pairs(xy, world.platform.board_range_m)
    rx, tx = np.concatenate([i, j]), np.concatenate([j, i])
    pose_rx, xy_tx, rng = world.pose[rx], world.pose[tx, :2], Draws(0)

    def median_ms(fn: Any) -> float:
        times = []
        for _ in range(ticks):
            t0 = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t0)
        return 1000 * statistics.median(times)

    parts = {
        "neighbour search (pairs within R)": median_ms(lambda: close_pairs(xy, world.platform.board_range_m)),
        "board model (eq. 2, 4-6 with noise)": median_ms(lambda: measure(world.rab, pose_rx, xy_tx, rng)),
        "  of which the noise draws": median_ms(lambda: rng.normals((len(rx), 3))),
        "contacts (pairs within 2r, pushes)": median_ms(lambda: resolve_contacts(xy, world.platform.body_radius_m)),
    }
    whole = timed_world_ticks(n, ticks=ticks, warmup=5)  # whole ticks of a moving flock
    parts["World.sense_batch (board model, channel, Rx arrays)"] = 1000 * statistics.median(whole.sense)
    parts["World.step (kinematics, contacts, watchdog, pairs and labels)"] = 1000 * statistics.median(whole.step)
    parts["RxBatch.encode (every robot's Rx bytes)"] = 1000 * statistics.median(whole.encode)
    lines = [f"{n} robots, {len(rx)} packets per tick, median of {ticks} calls:"]
    lines += [f"  {name:55s} {ms:7.2f} ms" for name, ms in parts.items()]
    return "\n".join(lines)


class _RecordingLink:
    """In-process agents whose every Rx (as bytes) is kept: the frames the agent profiles replay."""

    def __init__(self, n: int) -> None:
        from swarmsplit.world.links import InprocLink

        self.inner = InprocLink({i: _fresh_agent(i) for i in range(n)}, wire=True)
        self.stats, self.events = self.inner.stats, self.inner.events
        self.frames: list[dict[int, bytes]] = []

    def exchange(self, tick: int, rx: Any, timeout_s: float) -> Any:
        self.frames.append(rx.encode())
        return self.inner.exchange(tick, rx, timeout_s)


def _recorded_rx(world: Any) -> list[dict[int, bytes]]:
    """Every robot's Rx bytes, tick by tick, of a real run of `world` with `calibrated` agents in this process."""
    from swarmsplit.world.loop import Lockstep, run

    link = _RecordingLink(world.n)
    run(world, link, Lockstep(1.0))
    return link.frames


def _agent_frames(n: int, ticks: int) -> list[dict[int, bytes]]:
    """The Rx bytes of a recorded run with N agents (N = 10: the paper's scenario; otherwise the bench's, at the
    paper's density)."""
    from swarmsplit.tools.bench.system import scenario_for
    from swarmsplit.world.scenario import load_scenario
    from swarmsplit.world.sim import World

    dt = load_scenario().run.dt
    sc = load_scenario(None, {"run.duration_s": ticks * dt}) if n == 10 else scenario_for(n, ticks)
    return _recorded_rx(World(sc))


def _fresh_agents(frames: list[dict[int, bytes]]) -> dict[int, Any]:
    return {rid: _fresh_agent(rid) for rid in frames[0]}


def _fresh_agent(robot_id: int) -> Any:
    from swarmsplit.agents.interface import controller_factory
    from swarmsplit.agents.process import Agent

    return Agent(robot_id, controller_factory("pairing", "calibrated")(robot_id))


def profile_agent(n: int, ticks: int) -> str:
    """N agents' decode + control step + encode, as each agent process does it per tick (N = 10: the paper's
    scenario; otherwise the bench's, at the paper's density), replaying the Rx bytes of a recorded run."""
    import statistics
    import time

    from swarmsplit.bus_schema.messages import decode_rx

    frames = _agent_frames(n, ticks)
    fresh = _fresh_agents(frames)
    t0 = time.perf_counter()
    for data in frames:
        for rid, b in data.items():
            fresh[rid].handle(b)
    per = 1e6 * (time.perf_counter() - t0) / (len(frames) * n)
    packets = statistics.fmean(len(decode_rx(b).packets) for data in frames for b in data.values())
    fresh = _fresh_agents(frames)

    def go() -> None:
        for data in frames:
            for rid, b in data.items():
                fresh[rid].handle(b)

    head = f"{n} agents, {ticks} ticks: {per:.0f} us per agent and tick without the profiler"
    return head + f" ({packets:.1f} packets per Rx on average)\n" + _run(go)


def agent_breakdown(n: int, ticks: int, repeats: int = 5) -> str:
    """Each part of the agents' per-tick work (decode the Rx, the control step, encode the Tx), replaying the
    Rx bytes of a recorded run, without a profiler: the best of `repeats` passes over every agent-tick (a
    steadier number than one pass on a shared machine)."""
    import time

    import msgpack

    from swarmsplit.bus_schema.messages import decode_rx, encode, own_bearings

    frames = _agent_frames(n, ticks)
    data = [(rid, b) for frame in frames for rid, b in frame.items()]
    rxs = [(rid, decode_rx(b)) for rid, b in data]
    packets = [(rid, msgpack.unpackb(b)["pk"]) for rid, b in data]  # every Rx's packets, its bearings in them

    def best_us(run: Any, setup: Any = lambda: None) -> float:
        times = []
        for _ in range(repeats):
            state = setup()  # fresh controllers for every pass of the control step
            t0 = time.perf_counter()
            run(state)
            times.append(time.perf_counter() - t0)
        return 1e6 * min(times) / len(data)

    def decode(_: Any) -> None:
        for _rid, b in data:
            decode_rx(b)

    def step(agents: Any) -> None:
        for rid, rx in rxs:
            agents[rid].controller.step(rx)

    agents = _fresh_agents(frames)
    txs = [agents[rid].controller.step(rx) for rid, rx in rxs]

    def encode_all(_: Any) -> None:
        for tx in txs:
            encode(tx)

    def unpack(_: Any) -> None:
        for _rid, b in data:
            msgpack.unpackb(b)

    def bearings(_: Any) -> None:
        for rid, items in packets:
            own_bearings(items, rid)  # as decode_rx reads them: all checked, the receiver's kept

    parts = {
        "decode_rx": best_us(decode),
        "  of which msgpack.unpackb": best_us(unpack),
        "  of which bearing blocks": best_us(bearings),
        "Controller.step": best_us(step, lambda: _fresh_agents(frames)),
        "encode (Tx)": best_us(encode_all),
    }
    lines = [f"{n} agents, {ticks} ticks, best of {repeats} passes, per agent and tick:"]
    lines += [f"  {name:28s} {us:6.1f} us" for name, us in parts.items()]
    return "\n".join(lines)


def agent_wakeup(n: int, ticks: int, sleep_ms: float, evict_mb: int = 64) -> str:
    """CPU per Agent.handle for one robot of N, as an agent process lives it: called back to back (hot caches),
    with a sleep between calls (it wakes once a tick), and with the sleep and a sweep of `evict_mb` MB between
    calls (the other processes' working sets pass through the shared caches while it sleeps)."""
    import time

    from swarmsplit.tools.bench.system import scenario_for
    from swarmsplit.world.sim import World

    frames = [data[3] for data in _recorded_rx(World(scenario_for(n, ticks)))]  # robot 3's Rx bytes
    junk = bytearray(evict_mb << 20)
    lines = len(range(0, len(junk), 64))

    def evict() -> None:
        junk[::64] = bytes(lines)  # one write a cache line of the buffer

    variants = (
        ("back to back", 0.0, False),
        (f"{sleep_ms:g} ms sleep between calls", sleep_ms / 1000.0, False),
        (f"{sleep_ms:g} ms sleep and {evict_mb} MB swept between calls", sleep_ms / 1000.0, True),
    )
    out = [f"robot 3 of {n}, {len(frames)} ticks:"]
    for label, pause, sweep in variants:
        agent, cpu = _fresh_agent(3), 0.0
        for b in frames:
            if pause:
                time.sleep(pause)
            if sweep:
                evict()
            c0 = time.thread_time()
            agent.handle(b)
            cpu += time.thread_time() - c0
        out.append(f"  {label}: {1e6 * cpu / len(frames):.0f} us of CPU per tick (decode, control step, encode)")
    return "\n".join(out)


def _library(dso: str) -> str:
    """A perf sample's shared object, grouped: kernel, zenoh, numpy, the Python interpreter, libc/libm."""
    path = dso.strip("()")
    name = path.rsplit("/", 1)[-1]
    if "kernel" in name:
        return "kernel"
    if "zenoh" in name:
        return "zenoh"
    if "/numpy/" in path or "/numpy.libs/" in path or "openblas" in name:
        return "numpy"
    if "libpython" in name or (name.endswith(".so") and "cpython-" in name):
        return "Python interpreter and C modules"
    if name.startswith(("libc.", "libm.", "ld-linux", "[vdso]", "libgcc")):
        return "libc, libm"
    return name or "unknown"


def split_samples(lines: list[str], world_pid: int, agent_pids: set[int]) -> dict[tuple[str, str], int]:
    """Count `perf script -F pid,ip,dso` lines by (world | agents | idle | other, library)."""
    import collections

    counts: collections.Counter[tuple[str, str]] = collections.Counter()
    for line in lines:
        fields = line.split()
        if len(fields) < 2 or not fields[0].isdigit():
            continue
        pid = int(fields[0])
        if pid == 0:
            counts["idle", ""] += 1
            continue
        role = "world" if pid == world_pid else "agents" if pid in agent_pids else "other"
        counts[role, _library(fields[-1])] += 1
    return dict(counts)


def perf_profile(n: int, seconds: float, warmup_s: float | None = None) -> str:
    """Where a distributed run's CPU goes: a system-wide `perf record` of `swarmsplit run` (world and N agent
    processes, no recording), its samples split by process (world, agents, idle) and by library. Sampling
    starts `warmup_s` after the run (default 5 s + 0.4 s per robot: N agents start and join on 2 cores)."""
    import json
    import shutil
    import subprocess
    import sys
    import tempfile
    import time
    from pathlib import Path

    if shutil.which("perf") is None:
        raise SystemExit("--perf needs Linux perf (apt install linux-perf) and the right to profile every process")
    tmp = Path(tempfile.mkdtemp(prefix="swarmsplit-perf-"))
    try:
        from swarmsplit.world.scenario import load_scenario

        warmup_s = 5.0 + 0.4 * n if warmup_s is None else warmup_s
        # enough simulated time to outlast the sampling at 400 ticks a second
        duration = load_scenario().run.dt * 400 * (warmup_s + seconds + 30)
        cmd = [
            sys.executable,
            "-m",
            "swarmsplit.tools.cli",
            "run",
            "--no-record",
            "--quiet",
            "--robots",
            str(n),
            "--duration",
            f"{duration:.0f}",
            "--out",
            str(tmp / "run"),
        ]
        run = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            time.sleep(warmup_s)
            if run.poll() is not None:
                raise SystemExit(f"the run ended before sampling began (exit {run.returncode})")
            rec = subprocess.run(
                ["perf", "record", "-a", "-F", "499", "-o", str(tmp / "perf.data"), "--", "sleep", f"{seconds:g}"],
                capture_output=True,
                text=True,
            )
            if rec.returncode != 0:
                raise SystemExit(f"perf record failed: {rec.stderr.strip()[-500:]}")
        finally:
            run.terminate()  # the run stops its agents and writes a partial summary with their pids
            try:
                run.wait(timeout=60)
            except subprocess.TimeoutExpired:
                run.kill()  # its agents exit with their parent (--exit-with-parent)
                run.wait()
        summary = json.loads((tmp / "run" / "summary.json").read_text())
        agents = {a["pid"] for a in summary["agents"]}
        script = subprocess.run(
            ["perf", "script", "-i", str(tmp / "perf.data"), "-F", "pid,ip,dso"],
            capture_output=True,
            text=True,
            check=True,
        )
        counts = split_samples(script.stdout.splitlines(), run.pid, agents)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    total = sum(counts.values())
    lines = [
        f"{n} agents and the world, {seconds:g} s sampled on {len(os.sched_getaffinity(0))} CPUs, "
        f"{total} samples: share of all CPU time"
    ]
    for role in ("world", "agents", "other", "idle"):
        part = {lib: k for (r, lib), k in counts.items() if r == role}
        if not part:
            continue
        lines.append(f"  {role:8s} {100 * sum(part.values()) / total:5.1f} %")
        for lib, k in sorted(part.items(), key=lambda kv: -kv[1]):
            if lib and k / total >= 0.005:
                lines.append(f"    {lib:34s} {100 * k / total:5.1f} %")
    return "\n".join(lines)


def study_breakdown(n: int, preset: str = "calibrated", repeats: int = 3, *, batched: bool = True) -> str:
    """A study's run (the paper's scenario, 120 s, in process, no recording), its wall time a tick split into the
    robots' controller steps, the world's sensing and step, the rest of the in-process exchange, and the loop.
    `batched`: every robot stepped in one compiled loop, as a study runs (agents/batched.py); else each
    robot's own controller. Best of `repeats`."""
    import tempfile
    import time
    from pathlib import Path

    import swarmsplit.agents.batched as tb
    import swarmsplit.agents.controller as ac
    import swarmsplit.world.links as wl
    import swarmsplit.world.sim as ws
    from swarmsplit.tools.experiment.launch import RunRequest, run
    from swarmsplit.world.scenario import load_scenario

    steps = (tb, "step_all") if batched else (ac.PairingController, "step")
    exchange = (tb.BatchedControllers, "step") if batched else (wl.InprocLink, "exchange")
    parts = {
        "controller steps": steps,
        "world: sensing": (ws.World, "sense_batch"),
        "world: step": (ws.World, "step"),
        "exchange": exchange,
    }
    originals = {k: getattr(cls, name) for k, (cls, name) in parts.items()}
    spent: dict[str, float] = {}

    def timed(label: str, fn: Any) -> Any:
        def wrapper(*a: Any, **kw: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return fn(*a, **kw)
            finally:
                spent[label] = spent.get(label, 0.0) + time.perf_counter() - t0

        return wrapper

    scenario = load_scenario(None, {"run.robots": n})

    def one() -> tuple[float, int]:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            s = run(
                RunRequest(
                    scenario,
                    preset,
                    Path(tmp),
                    transport="inproc",
                    record=False,
                    progress=False,
                    keep_trajectory=False,
                    batched=batched,
                )
            ).summary
            return time.perf_counter() - t0, s.ticks

    one()  # imports, numba's cache
    best: tuple[float, dict[str, float], int] | None = None
    for _ in range(repeats):
        spent.clear()
        for k, (cls, name) in parts.items():
            setattr(cls, name, timed(k, originals[k]))
        try:
            wall, ticks = one()
        finally:
            for k, (cls, name) in parts.items():
                setattr(cls, name, originals[k])
        if best is None or wall < best[0]:
            best = (wall, dict(spent), ticks)
    wall, spent_best, ticks = best  # type: ignore[misc]
    ms = {k: 1e3 * v / ticks for k, v in spent_best.items()}
    total = 1e3 * wall / ticks
    rows = [
        ("controller steps", ms["controller steps"]),
        ("world: sensing", ms["world: sensing"]),
        ("world: step", ms["world: step"]),
        ("exchange, besides the steps", ms["exchange"] - ms["controller steps"]),
        ("loop, start and end", total - ms["world: sensing"] - ms["world: step"] - ms["exchange"]),
    ]
    how = "all robots in one compiled loop" if batched else "each robot's own controller"
    lines = [
        f"{n} robots, preset {preset}, {ticks} ticks in process ({how}), best of {repeats}: {wall:.2f} s a run, "
        f"{total:.3f} ms a tick",
        "",
        "| part | ms a tick | share |",
        "|---|---|---|",
    ]
    lines += [f"| {k} | {v:.3f} | {100 * v / total:.0f} % |" for k, v in rows]
    return "\n".join(lines)


def _run(fn) -> str:
    prof = cProfile.Profile()
    prof.enable()
    fn()
    prof.disable()
    out = io.StringIO()
    pstats.Stats(prof, stream=out).sort_stats("tottime").print_stats(12)
    return out.getvalue()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--robots", type=int, default=None, help="robots (default: 1000 for the world, 10 with --agent)")
    p.add_argument("--ticks", type=int, default=10)
    p.add_argument("--agent", action="store_true", help="profile the agents' per-tick work instead of the world")
    p.add_argument(
        "--agent-wakeup",
        type=float,
        default=None,
        metavar="MS",
        help="compare one agent's CPU per tick back to back and with a sleep of MS between ticks",
    )
    p.add_argument(
        "--breakdown",
        action="store_true",
        help="time each part of a world tick, or with --agent of an agent's tick (no profiler)",
    )
    p.add_argument(
        "--perf",
        action="store_true",
        help="a system-wide Linux perf profile of a distributed run, split by process and library",
    )
    p.add_argument("--seconds", type=float, default=8.0, help="with --perf: seconds sampled (default: 8)")
    p.add_argument("--study", action="store_true", help="where an in-process run of the paper's scenario spends a tick")
    p.add_argument("--preset", default="calibrated", help="with --study (default: calibrated)")
    p.add_argument(
        "--per-robot",
        action="store_true",
        help="with --study: each robot's own controller, not the batched loop a study runs",
    )
    args = p.parse_args()
    if args.study:
        print(study_breakdown(args.robots or 10, args.preset, batched=not args.per_robot))
    elif args.perf:
        print(perf_profile(args.robots or 10, args.seconds))
    elif args.breakdown and args.agent:
        print(agent_breakdown(args.robots or 10, args.ticks))
    elif args.breakdown:
        print(world_breakdown(args.robots or 1000, args.ticks))
    elif args.agent_wakeup is not None:
        print(agent_wakeup(args.robots or 10, args.ticks, args.agent_wakeup))
    else:
        if args.agent:
            print(profile_agent(args.robots or 10, args.ticks))
        else:
            print(profile_world(args.robots or 1000, args.ticks))


if __name__ == "__main__":
    main()
