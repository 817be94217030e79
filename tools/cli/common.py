"""What every `swarmsplit` command shares: the parser that says an error in one line, and the flags every command
takes. A command's own flags come from its options class (tools/options.py), each declared there once."""

from __future__ import annotations

import argparse
from typing import Any, NoReturn


def one_line(text: str) -> str:
    """An error as one printable line: a user's bytes (a newline, a control character) escaped, not printed."""
    return "".join(ch if ch.isprintable() else repr(ch)[1:-1] for ch in " ".join(text.split("\n")))


class Parser(argparse.ArgumentParser):
    """argparse with a one-line error (the option and what is wrong with it; --help has the usage)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {one_line(message)} (see {self.prog} --help)\n")


def add_check(p: Any) -> None:
    """`--check` after the command (`swarmsplit run --check`), as before it (`swarmsplit --check run`)."""
    p.add_argument(
        "--check",
        dest="check_here",
        action="store_true",
        help="check every option and file of the command; start nothing",
    )


def subcommand(sub: Any, name: str, **kw: Any) -> argparse.ArgumentParser:
    """A command's parser, with the flags every command takes."""
    p = sub.add_parser(name, **kw)
    add_check(p)
    return p
