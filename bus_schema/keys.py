"""Key expressions of the bus, in one place.

swarmsplit/<run>/robot/<id>/rx      world -> robot id   (Rx)
swarmsplit/<run>/robot/<id>/tx      robot id -> world   (Tx)
swarmsplit/<run>/robot/<id>/view    robot id -> world   (View, when asked: for the recording)
swarmsplit/<run>/control            world -> everyone   (Control: end of run)
swarmsplit/<run>/alive/world/<n>    liveliness token of the world, which runs robots 0..n-1
swarmsplit/<run>/alive/robot/<id>   liveliness token of robot id
"""

from __future__ import annotations

import re
from dataclasses import dataclass

PREFIX = "swarmsplit"
_RUN_RE = re.compile(r"^[A-Za-z0-9_-]{1,64}$")


@dataclass(frozen=True, slots=True)
class Keys:
    """All key expressions of one run."""

    run: str

    def __post_init__(self) -> None:
        if not _RUN_RE.match(self.run):
            raise ValueError(f"run id {self.run!r}: use 1-64 letters, digits, '_' or '-'")

    @property
    def base(self) -> str:
        return f"{PREFIX}/{self.run}"

    def rx(self, robot_id: int) -> str:
        return f"{self.base}/robot/{int(robot_id)}/rx"

    def tx(self, robot_id: int) -> str:
        return f"{self.base}/robot/{int(robot_id)}/tx"

    def view(self, robot_id: int) -> str:
        return f"{self.base}/robot/{int(robot_id)}/view"

    @property
    def control(self) -> str:
        return f"{self.base}/control"

    @property
    def alive_world(self) -> str:
        """The world's token, whatever its robot count (to watch it, or to grant it)."""
        return f"{self.base}/alive/world/*"

    def world_token(self, robots: int) -> str:
        """The world's token: it says how many robots the run has, so that a robot outside them learns it."""
        return f"{self.base}/alive/world/{int(robots)}"

    def world_robots_of(self, key: str) -> int | None:
        """The robot count in the world's token `.../alive/world/<n>`, or None for any other key."""
        head, _, n = str(key).rpartition("/")
        return int(n) if head == f"{self.base}/alive/world" and n.isdigit() else None

    def alive_robot(self, robot_id: int) -> str:
        return f"{self.base}/alive/robot/{int(robot_id)}"

    @property
    def alive_robots(self) -> str:
        return f"{self.base}/alive/robot/*"

    def robot_id_of(self, key: str) -> int | None:
        """The robot id in `.../robot/<id>/rx|tx|view` or `.../alive/robot/<id>`, or None for any other key."""
        parts = str(key).split("/")
        base = self.base.split("/")
        if parts[: len(base)] != base:
            return None
        rest = parts[len(base) :]
        if len(rest) == 3 and rest[0] == "robot" and rest[2] in ("rx", "tx", "view"):
            s = rest[1]
        elif len(rest) == 3 and rest[:2] == ["alive", "robot"]:
            s = rest[2]
        else:
            return None
        return int(s) if s.isdigit() and len(s) < 7 else None
