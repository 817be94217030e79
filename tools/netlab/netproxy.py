"""A userspace TCP proxy that degrades the byte stream the way a bad network does to a TCP connection.

`swarmsplit netproxy --listen HOST:PORT --to HOST:PORT --delay-ms 20 --jitter-ms 10 --loss 0.05` forwards every
connection, both ways, holding each chunk of bytes back before passing it on:

- delay and jitter: each chunk leaves `delay + U(-jitter, jitter)` ms after it arrived, but never before the
  chunk ahead of it (TCP delivers a stream in order, so a late chunk holds back those behind it);
- loss: a chunk is "lost" with probability `loss` and costs one retransmission timeout more (`--rto-ms`,
  Linux's minimum 200 ms by default): on TCP, loss is delay and head-of-line blocking, never a gap.

It stands in for `tc netem` where the kernel has no netem qdisc; a partition is a link taken down
(`ip link set DEV down`), which the proxy's connections ride out as TCP does. Seeded (`--seed`), so a fault
is the same from one run to the next. Used by the network tests (tests/system/test_network_faults.py) and
`python -m swarmsplit.tools.netlab.netfaults`; useful on its own to try a WAN's delay on one machine.
"""

from __future__ import annotations

import argparse
import asyncio
import random
import signal
import sys
import time
from dataclasses import dataclass

CHUNK = 65536


@dataclass(frozen=True, slots=True)
class Impairment:
    """What the proxy does to every chunk, in each direction."""

    delay_ms: float = 0.0
    jitter_ms: float = 0.0
    loss: float = 0.0
    rto_ms: float = 200.0

    def __post_init__(self) -> None:
        if not all(0.0 <= v <= 600_000.0 for v in (self.delay_ms, self.jitter_ms, self.rto_ms)):  # NaN fails too
            raise ValueError("--delay-ms, --jitter-ms and --rto-ms take 0 to 600000 ms")
        if not 0.0 <= self.loss < 1.0:
            raise ValueError(f"--loss {self.loss}: expected 0 <= loss < 1")

    def hold_s(self, rng: random.Random) -> float:
        """How long one chunk is held back (before the in-order rule)."""
        ms = self.delay_ms + (rng.uniform(-self.jitter_ms, self.jitter_ms) if self.jitter_ms else 0.0)
        if self.loss and rng.random() < self.loss:
            ms += self.rto_ms  # lost once, sent again a retransmission timeout later
        return max(0.0, ms) / 1000.0


async def _pump(
    reader: asyncio.StreamReader, writer: asyncio.StreamWriter, imp: Impairment, rng: random.Random
) -> None:
    """Copy one direction, each chunk released at its time and in order."""
    queue: asyncio.Queue[tuple[float, bytes] | None] = asyncio.Queue()
    loop = asyncio.get_running_loop()

    async def release() -> None:
        while (item := await queue.get()) is not None:
            due, data = item
            wait = due - loop.time()
            if wait > 0:
                await asyncio.sleep(wait)
            writer.write(data)
            await writer.drain()
        writer.close()

    sender = asyncio.create_task(release())
    last_due = 0.0
    try:
        while data := await reader.read(CHUNK):
            last_due = max(last_due, loop.time() + imp.hold_s(rng))  # in order: never before the one ahead
            queue.put_nowait((last_due, data))
    except (ConnectionError, OSError):
        pass
    finally:
        queue.put_nowait(None)
        try:
            await sender
        except (ConnectionError, OSError):
            pass


async def serve(
    listen: tuple[str, int], to: tuple[str, int], imp: Impairment, seed: int = 0, ready: asyncio.Event | None = None
) -> None:
    """Proxy every connection to `listen` on to `to` until cancelled."""
    counter = [0]

    async def handle(cr: asyncio.StreamReader, cw: asyncio.StreamWriter) -> None:
        counter[0] += 1
        rng_up, rng_down = random.Random(seed * 1000 + 2 * counter[0]), random.Random(seed * 1000 + 2 * counter[0] + 1)
        try:
            ur, uw = await asyncio.open_connection(*to)
        except OSError:
            cw.close()
            return
        await asyncio.gather(_pump(cr, uw, imp, rng_up), _pump(ur, cw, imp, rng_down), return_exceptions=True)

    server = await asyncio.start_server(handle, *listen, reuse_address=True)
    if ready is not None:
        ready.set()
    async with server:
        await server.serve_forever()


def _address(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    try:
        if not sep or not host:
            raise ValueError
        return host, int(port)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected HOST:PORT, e.g. 127.0.0.1:7448") from None


DESCRIPTION = __doc__.split("\n\n")[0]


def add_args(p: argparse.ArgumentParser) -> None:
    """The proxy's options (`swarmsplit netproxy` and `python -m swarmsplit.tools.netlab.netproxy`)."""
    p.add_argument("--listen", type=_address, required=True, metavar="HOST:PORT", help="where clients connect")
    p.add_argument("--to", type=_address, required=True, metavar="HOST:PORT", help="where to forward")
    p.add_argument("--delay-ms", type=float, default=0.0, help="one-way delay added to each chunk (default: 0)")
    p.add_argument("--jitter-ms", type=float, default=0.0, help="uniform +- jitter on that delay (default: 0)")
    p.add_argument("--loss", type=float, default=0.0, help="chance a chunk is lost and resent (default: 0)")
    p.add_argument("--rto-ms", type=float, default=200.0, help="the delay a loss costs (default: 200)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="swarmsplit netproxy", description=DESCRIPTION)
    add_args(p)
    return run(p.parse_args(argv))


def run(args: argparse.Namespace) -> int:
    """Serve until SIGTERM or Ctrl-C."""
    try:
        imp = Impairment(args.delay_ms, args.jitter_ms, args.loss, args.rto_ms)
    except ValueError as exc:
        print(f"swarmsplit netproxy: error: {exc}", file=sys.stderr)
        return 2
    if not (0 < args.listen[1] < 65536 and 0 < args.to[1] < 65536):
        print("swarmsplit netproxy: error: --listen and --to: a port is 1-65535", file=sys.stderr)
        return 2
    if getattr(args, "check", False):
        print("swarmsplit netproxy: check passed; nothing started")
        return 0
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    print(
        f"netproxy: {args.listen[0]}:{args.listen[1]} -> {args.to[0]}:{args.to[1]}, {imp}", file=sys.stderr, flush=True
    )
    t0 = time.monotonic()
    try:
        asyncio.run(serve(args.listen, args.to, imp, args.seed))
    except OSError as exc:
        print(f"swarmsplit netproxy: error: cannot listen on {args.listen[0]}:{args.listen[1]}: {exc}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, SystemExit):
        pass
    print(f"netproxy: stopped after {time.monotonic() - t0:.1f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
