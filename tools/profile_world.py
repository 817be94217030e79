"""Where the world's time goes at large N, and where an agent's time goes per tick (cProfile).

python -m tools.profile_world --robots 1000 --ticks 10
python -m tools.profile_world --agent --ticks 300
python -m tools.profile_world --agent-wakeup 3 --ticks 600
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
from typing import Any


def profile_world(n: int, ticks: int) -> str:
    from tools.bench import square_for
    from world.scenario import load_scenario
    from world.sim import World

    sc = load_scenario(
        None,
        {"run.robots": n, "init.square_m": square_for(n), "lockstep.watchdog_ticks": 1000,
         "run.duration_s": (ticks + 2) * 0.064},
    )  # fmt: skip
    world = World(sc)

    def go() -> None:
        for _ in range(ticks):
            world.sense_batch().encode()
            world.step({})

    return _run(go)


def _recorded_rx(world: Any, ticks: int) -> list[dict[int, bytes]]:
    """Every robot's Rx bytes, tick by tick, of a real run of `world` with `calibrated` agents in this process."""
    from agents.config import load_preset
    from agents.controller import Controller
    from agents.process import Agent
    from bus_schema.messages import decode_tx

    cfg = load_preset("calibrated")
    agents = {i: Agent(i, Controller(i, cfg)) for i in range(world.n)}
    frames = []
    for _ in range(ticks):
        data = world.sense_batch().encode()
        frames.append(data)
        world.step({rid: decode_tx(agents[rid].handle(b)) for rid, b in data.items()})
    return frames


def _fresh_agent(robot_id: int) -> Any:
    from agents.config import load_preset
    from agents.controller import Controller
    from agents.process import Agent

    return Agent(robot_id, Controller(robot_id, load_preset("calibrated")))


def profile_agent(ticks: int) -> str:
    """Ten agents' decode + control step + encode, as each agent process does it per tick."""
    from world.scenario import load_scenario
    from world.sim import World

    frames = _recorded_rx(World(load_scenario(None, {"run.duration_s": (ticks + 2) * 0.064})), ticks)
    fresh = {rid: _fresh_agent(rid) for rid in frames[0]}

    def go() -> None:
        for data in frames:
            for rid, b in data.items():
                fresh[rid].handle(b)

    return _run(go)


def agent_wakeup(ticks: int, sleep_ms: float) -> str:
    """CPU per Agent.handle for one robot, called back to back (hot caches) and with a sleep between calls,
    as an agent process lives: it wakes once per tick while other processes run."""
    import time

    from tools.bench import scenario_for
    from world.sim import World

    frames = [data[3] for data in _recorded_rx(World(scenario_for(10, ticks)), ticks)]  # robot 3's Rx bytes
    out = []
    for label, pause in (("back to back", 0.0), (f"{sleep_ms:g} ms sleep between calls", sleep_ms / 1000.0)):
        agent, cpu = _fresh_agent(3), 0.0
        for b in frames:
            if pause:
                time.sleep(pause)
            c0 = time.thread_time()
            agent.handle(b)
            cpu += time.thread_time() - c0
        out.append(f"{label}: {1e6 * cpu / len(frames):.0f} us of CPU per tick (decode, control step, encode)")
    return "\n".join(out)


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
    p.add_argument("--robots", type=int, default=1000)
    p.add_argument("--ticks", type=int, default=10)
    p.add_argument("--agent", action="store_true", help="profile the agents' per-tick work instead of the world")
    p.add_argument(
        "--agent-wakeup",
        type=float,
        default=None,
        metavar="MS",
        help="compare one agent's CPU per tick back to back and with a sleep of MS between ticks",
    )
    args = p.parse_args()
    if args.agent_wakeup is not None:
        print(agent_wakeup(args.ticks, args.agent_wakeup))
    else:
        print(profile_agent(args.ticks) if args.agent else profile_world(args.robots, args.ticks))


if __name__ == "__main__":
    main()
