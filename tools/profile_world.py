"""Where the world's time goes at large N, and where an agent's time goes per tick (cProfile).

python -m tools.profile_world --robots 1000 --ticks 10
python -m tools.profile_world --agent --ticks 300
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats

from bus_schema.messages import encode_all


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
            encode_all(world.sense())
            world.step({})

    return _run(go)


def profile_agent(ticks: int) -> str:
    """Ten agents' decode + control step + encode, as each agent process does it per tick."""
    from agents.config import load_preset
    from agents.controller import Controller
    from agents.process import Agent
    from bus_schema.messages import decode_tx
    from world.scenario import load_scenario
    from world.sim import World

    world = World(load_scenario(None, {"run.duration_s": (ticks + 2) * 0.064}))
    cfg = load_preset("calibrated")
    agents = {i: Agent(i, Controller(i, cfg)) for i in range(world.n)}
    frames = []
    for _ in range(ticks):  # record the Rx bytes of a real run first
        data = encode_all(world.sense())
        frames.append(data)
        world.step({rid: decode_tx(agents[rid].handle(b)) for rid, b in data.items()})
    fresh = {i: Agent(i, Controller(i, cfg)) for i in range(world.n)}

    def go() -> None:
        for data in frames:
            for rid, b in data.items():
                fresh[rid].handle(b)

    return _run(go)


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
    args = p.parse_args()
    print(profile_agent(args.ticks) if args.agent else profile_world(args.robots, args.ticks))


if __name__ == "__main__":
    main()
