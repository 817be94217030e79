"""The bare-bus robot of `swarmsplit bench`'s floor: it answers every message at once, decoding nothing.

Each message it receives starts with an 8-byte tick tag; it answers with that tag and `--reply-bytes` - 8
bytes of padding, so that the world's exchange carries messages of a real run's sizes with no controller and
no decoding at either end. It lives on the bus as a robot does (agents.process.run_robot).

    python -m swarmsplit.tools.bench.echo_robot --id 3 --run RUN --connect tcp/127.0.0.1:7447 --reply-bytes 400
"""

from __future__ import annotations

import sys
import time

from swarmsplit.agents.process import robot_parser, run_robot


class EchoAgent:
    """Answers each Rx with its tick tag and padding."""

    def __init__(self, robot_id: int, reply_bytes: int) -> None:
        self.robot_id = robot_id
        self.received = 0
        self.rejected = 0
        self.last_message = time.monotonic()
        self.publish_cpu_s = 0.0
        self._pad = bytes(max(0, reply_bytes - 8))

    def handle(self, data: bytes) -> bytes:
        self.last_message = time.monotonic()
        self.received += 1
        return data[:8] + self._pad


def main(argv: list[str] | None = None) -> int:
    p = robot_parser("swarmsplit-echo-robot", "Answer every message with its tick tag: the bench's bare bus.")
    p.add_argument("--reply-bytes", type=int, default=8, help="size of each answer (default: 8)")
    args = p.parse_args(argv)
    return run_robot(EchoAgent(args.id, args.reply_bytes), args)


if __name__ == "__main__":
    sys.exit(main())
