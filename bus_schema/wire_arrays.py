"""The Rx wire form written from arrays, for the world: thousands of packets a tick without a Python object each.

The bytes are exactly those of `messages.encode` for the same messages (tests/test_schema.py checks it);
only the world imports this module (it needs numpy, which agent processes never load).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from bus_schema.messages import PACKET_HEAD_BYTES, rx_head, rx_tail

# messages._PACKET_HEAD (">BBIBdBdBQ") as a numpy record: the msgpack type byte before each field
PACKET_HEAD_DTYPE = np.dtype(
    [("array5", "u1"), ("t_sender", "u1"), ("sender", ">u4"), ("t_range", "u1"), ("range", ">f8"),
     ("t_bearing", "u1"), ("bearing", ">f8"), ("t_tick", "u1"), ("tick", ">u8")]
)  # fmt: skip
assert PACKET_HEAD_DTYPE.itemsize == PACKET_HEAD_BYTES


def packet_heads(sender: np.ndarray, range_m: np.ndarray, bearing: np.ndarray, tick: np.ndarray) -> list[bytes]:
    """The wire head of each packet (sender, range, bearing, measuring tick), one bytes object per packet."""
    m = len(sender)
    h = np.empty(m, dtype=PACKET_HEAD_DTYPE)
    h["array5"], h["t_sender"], h["t_range"], h["t_bearing"], h["t_tick"] = 0x95, 0xCE, 0xCB, 0xCB, 0xCF
    h["sender"], h["range"], h["bearing"], h["tick"] = sender, range_m, bearing, tick
    raw = h.tobytes()
    size = PACKET_HEAD_BYTES
    return [raw[k : k + size] for k in range(0, m * size, size)]


def encode_rx_arrays(
    tick: int,
    t: float,
    odometry: Sequence[Sequence[float]],
    stimulus: dict[int, tuple[float, float]],
    offsets: Sequence[int],
    heads: list[bytes],
    payloads: list[bytes],
) -> dict[int, bytes]:
    """Every robot's Rx bytes: robot r gets packets offsets[r]:offsets[r + 1], packet n being heads[n] followed
    by payloads[n] (its sender's payload bytes, from `messages.encode_payload`)."""
    pieces: list[bytes] = [b""] * (2 * len(heads))
    pieces[0::2] = heads
    pieces[1::2] = payloads
    out = {}
    join = b"".join
    for rid in range(len(offsets) - 1):
        a, b = offsets[rid], offsets[rid + 1]
        out[rid] = join((rx_head(rid, tick, t, odometry[rid], b - a), join(pieces[2 * a : 2 * b]),
                         rx_tail(stimulus.get(rid))))  # fmt: skip
    return out
