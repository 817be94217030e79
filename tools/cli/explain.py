"""`swarmsplit explain`: why one run split or did not, from the robots' own view of it."""

from __future__ import annotations

import argparse
import sys
import textwrap
from pathlib import Path
from typing import Any

from swarmsplit.runtime.options import add_flags, from_args
from swarmsplit.runtime.processes import Exit
from swarmsplit.tools.cli.common import subcommand
from swarmsplit.tools.options import CLI_DEFAULTS, ExplainOptions

EPILOG = """\
examples:
  swarmsplit explain runs/latest                                   the last run, made again as it was
  swarmsplit explain --preset robust --scenario real_board --seed 1403
  swarmsplit explain --preset calibrated --seed 900 --window 35,60 --set channel.loss=0.1
  swarmsplit explain studies/loss                                  every run of a study that did not split, a row each
  swarmsplit explain studies/results/robust-t40 --where scenario=real_board
                                                                   a committed study's, made again from its sweep.json
  swarmsplit explain studies/results/robust-t40/cells/RUN          one of them, drawn (RUN: the table's run column)

outputs in --out: explain.png (four panels over time: in whose chain of leaders each robot is, or a loop of
leaders; how excited each stimulated robot looks to the others against c*; how many robots each leads; the
criterion's groups), explain.md (the lines printed, with the figure), and the run made again: summary.json,
trajectory.npz. Of a study: table.md and table.csv, a row per run (default --out STUDY/explain). A study's runs
are those in its cells/, or, where it keeps none (a committed study: sweep.json and results.csv), each of its
results.csv's rows made again from its sweep.json and checked against the row; STUDY/cells/RUN is one of them.
exit status: 0 explained (whether or not the run split), 1 the run failed, 2 bad input, 130 interrupted.
"""


def add(sub: Any) -> None:
    p = subcommand(
        sub,
        "explain",
        help="why a run split or did not: who followed whom around the stimulus, in lines and a figure",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description=textwrap.fill(
            "Make a run again in this process (the same bits as its robot processes) with every robot's "
            "view of every tick, and say why it split or did not: who followed each stimulated robot after t_on and "
            "when each left it, where the chains of leaders end at t_off, when the stimulated robots' groups parted "
            "and met again; and draw it. The run is a run's directory, made again as it was, or the one the flags "
            "describe, as `swarmsplit run` takes them. A study's directory (a sweep's, with its runs or only its "
            "sweep.json and results.csv) gives a table instead: a row for each of its runs that did not split, each "
            "made again so.",
            width=100,
        ),
        epilog=EPILOG,
    )
    p.add_argument(
        "run",
        nargs="?",
        type=Path,
        metavar="RUN|STUDY",
        help="a run's directory or its summary.json, or a study's directory (default: the run the flags describe)",
    )
    add_flags(p, ExplainOptions, defaults=CLI_DEFAULTS)
    p.set_defaults(func=cmd_explain)


def cmd_explain(args: argparse.Namespace) -> int:
    from swarmsplit.tools import api  # the API loads the world; `swarmsplit agent` must not
    from swarmsplit.tools.cli.run import verdict_line

    kw = from_args(ExplainOptions, args)
    if args.check:
        api.explain(**kw, check=True)
        print("swarmsplit explain: check passed; nothing run")
        return Exit.OK
    e = api.explain(**kw)
    assert e is not None
    for w in e.warnings:
        print(f"swarmsplit explain: warning: {w}", file=sys.stderr)
    if isinstance(e, api.StudyExplanation):
        print(e.markdown.rstrip())
        print(f"table: {e.out / 'table.md'}, {e.out / 'table.csv'}")
        return Exit.OK
    s = e.summary
    if e.figure is None:  # the run did not complete: its summary.json in --out says how far it came
        print(f"swarmsplit explain: {e.text} (what it ran: {e.out / 'summary.json'})", file=sys.stderr)
        return e.exit_code
    print(f"{e.title}: {verdict_line(s)}")
    print("\n".join(e.lines))
    print(f"figure: {e.figure}\nreport: {e.out / 'explain.md'}")
    return Exit.OK
