"""`swarmsplit view`: a run's recording in the rerun viewer, several side by side, or a screenshot of it."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from swarmsplit.runtime.options import add_flags, from_args
from swarmsplit.tools.cli.common import subcommand
from swarmsplit.tools.options import ViewOptions


def add(sub: Any) -> None:
    p = subcommand(
        sub,
        "view",
        help="open the rerun viewer on a run, or on several side by side",
        description="Open a run's recording in the rerun viewer; with several run directories, one recording of all "
        "of them replayed from their trajectories side by side on one timeline (the paper's three panels each).",
    )
    p.add_argument("dirs", nargs="+", metavar="DIR", help="a run directory (or an .rrd file); several: side by side")
    add_flags(p, ViewOptions)
    p.add_argument(
        "--screenshot",
        type=Path,
        metavar="PNG",
        help="serve the web viewer on loopback, screenshot it at the run's end with headless Chromium, and exit "
        '(needs chromium and pip install -e ".[view]")',
    )
    p.set_defaults(func=cmd_view)


def cmd_view(args: argparse.Namespace) -> int:
    from swarmsplit.tools import api  # the API loads the world; `swarmsplit agent` must not

    if args.screenshot:
        if args.check:
            api.screenshot(args.dirs, args.screenshot, check=True)
            print("swarmsplit view: check passed; nothing opened")
            return 0
        ok = api.screenshot(args.dirs, args.screenshot)
        print(f"screenshot: {args.screenshot}" + ("" if ok else " (the panels did not all appear before the timeout)"))
        return 0 if ok else 1
    kw = from_args(ViewOptions, args)
    if args.check:
        api.view(args.dirs, **kw, check=True)
        print("swarmsplit view: check passed; nothing opened")
        return 0
    try:
        return api.view(args.dirs, **kw)
    except KeyboardInterrupt:
        return 130
