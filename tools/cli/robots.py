"""`swarmsplit agent`: robot processes that join a world (on this host or another), with the robot's own flags."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from swarmsplit.agents.config import preset_sets
from swarmsplit.agents.process import add_controller_args, add_robot_timeouts, robot_id, start_robot
from swarmsplit.bus_schema.messages import MAX_ROBOT_ID
from swarmsplit.runtime.processes import Exit, stop
from swarmsplit.runtime.typed_toml import ConfigError, parse_sets
from swarmsplit.runtime.zenoh_session import add_zenoh_args
from swarmsplit.tools.cli.common import subcommand


def add(sub: Any) -> None:
    p = subcommand(
        sub,
        "agent",
        help="run robot process(es) that join a world",
        description="Run one robot (--id) or several (--ids 0-4, one process each) that connect to a world's endpoint.",
    )
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--id", type=robot_id, help="robot id")
    g.add_argument("--ids", help="several robot ids, e.g. 0-4 or 0,2,5")
    p.add_argument("--run", required=True, help="run id the world printed")
    add_controller_args(p)
    p.add_argument(
        "--credentials-dir",
        type=Path,
        metavar="DIR",
        help="directory with robot-<i>.json credentials files, as `swarmsplit world` printed",
    )
    add_robot_timeouts(p)
    add_zenoh_args(p, default_mode="client")
    p.set_defaults(func=cmd_agent)


def parse_ids(text: str) -> list[int]:
    """`0-4` or `0,2,5`: robot ids, each once, from 0 to MAX_ROBOT_ID; ConfigError naming what is wrong."""
    ids: list[int] = []
    for part in text.split(","):
        lo, sep, hi = part.strip().partition("-")
        try:
            first, last = int(lo), int(hi) if sep else int(lo)
        except ValueError:
            raise ConfigError(f"--ids {text!r}: expected ids like 0-4 or 0,2,5") from None
        if last < first:
            raise ConfigError(
                f"--ids {text!r}: the range {part.strip()} runs backwards (its first id is above its last)"
            )
        ids.extend(range(first, last + 1))
    bad = [i for i in ids if not 0 <= i <= MAX_ROBOT_ID]
    if bad:
        raise ConfigError(f"--ids {text!r}: robot id {bad[0]} is outside 0 to {MAX_ROBOT_ID}")
    twice = sorted({i for i in ids if ids.count(i) > 1})
    if twice:
        raise ConfigError(f"--ids {text!r}: robot {twice[0]} is given twice")
    return ids


def credentials_of(args: argparse.Namespace, robot_id: int) -> Path | None:
    return args.credentials_dir / f"robot-{robot_id}.json" if args.credentials_dir else None


def cmd_agent(args: argparse.Namespace) -> int:
    ids = parse_ids(args.ids) if args.ids else [args.id]
    if args.world_timeout_s <= 0 or args.idle_timeout_s <= 0:
        raise ConfigError("--world-timeout-s and --idle-timeout-s take a time > 0")
    if args.check:
        from swarmsplit.agents.interface import controller_factory
        from swarmsplit.runtime.security import load_credentials
        from swarmsplit.runtime.zenoh_session import make_config

        controller_factory(args.controller, args.preset, preset_sets(parse_sets(args.set)))(ids[0])
        make_config(
            mode=args.mode, connect=args.connect, listen=args.listen, config_file=args.zenoh_config, tls_dir=args.tls
        )
        for i in ids if args.credentials_dir else []:
            try:
                load_credentials(credentials_of(args, i))
            except ValueError as exc:
                raise ConfigError(f"--credentials-dir: {exc}") from None
        print(f"swarmsplit agent: check passed: robots {ids[0]}-{ids[-1]}; nothing started")
        return Exit.OK
    if len(ids) == 1:  # this process is the robot
        args.credentials = credentials_of(args, ids[0])
        return start_robot(ids[0], args)
    # several: one process each, as `swarmsplit run` starts them (tools/experiment/launch.py)
    from swarmsplit.agents.process import spawn_agent

    extra = [
        "--mode",
        args.mode,
        "--world-timeout-s",
        str(args.world_timeout_s),
        "--idle-timeout-s",
        str(args.idle_timeout_s),
    ]
    extra += [x for e in args.connect[1:] for x in ("--connect", e)] + [x for e in args.listen for x in ("--listen", e)]
    extra += ["--zenoh-config", args.zenoh_config] if args.zenoh_config else []
    extra += ["--tls", str(args.tls)] if args.tls else []
    procs = [
        spawn_agent(
            i,
            run_id=args.run,
            endpoint=args.connect[0] if args.connect else None,
            log=None,
            preset=args.preset,
            controller=args.controller,
            overrides=preset_sets(parse_sets(args.set)),
            credentials=credentials_of(args, i),
            extra=extra,
            own_session=False,
        )
        for i in ids
    ]
    try:
        codes = [p.wait() for p in procs]
    except KeyboardInterrupt:
        stop(procs)
        return Exit.INTERRUPTED
    return max(codes, default=0)
