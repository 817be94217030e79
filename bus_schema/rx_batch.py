"""Every robot's Rx of one tick as arrays, and its wire form written from them (for the world).

The world senses thousands of packets a tick; building a Python object per packet only to encode it again
would cost more than the sensing. `RxBatch` keeps them as one record array and gives either the messages
(`messages()`) or every robot's wire bytes (`encode()`): exactly the bytes `messages.encode` gives for the
same messages (tests check it). Only the world imports this module: it needs numpy, which robot processes
never load.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from bus_schema.messages import PACKET_HEAD_BYTES, Packet, Payload, Rx, encode_all, encode_payload, rx_head, rx_tail

# one packet as the board measured it: who sent it, range and bearing as measured, the sender's tick (its
# payload's) and the tick the board measured range and bearing
PACKET_DTYPE = np.dtype([("sender", np.int64), ("range", np.float64), ("bearing", np.float64), ("tick", np.int64),
                         ("measured", np.int64)])  # fmt: skip

# messages._PACKET_HEAD (">BBIBdBdBQBH") as a numpy record: the msgpack type byte before each field
PACKET_HEAD_DTYPE = np.dtype(
    [("array6", "u1"), ("t_sender", "u1"), ("sender", ">u4"), ("t_range", "u1"), ("range", ">f8"),
     ("t_bearing", "u1"), ("bearing", ">f8"), ("t_tick", "u1"), ("tick", ">u8"), ("t_age", "u1"), ("age", ">u2")]
)  # fmt: skip
assert PACKET_HEAD_DTYPE.itemsize == PACKET_HEAD_BYTES


@dataclass(frozen=True, slots=True)
class RxBatch:
    """Every robot's Rx of one tick: robot r's packets are rows offsets[r]:offsets[r + 1] of `packets`
    (PACKET_DTYPE), each carrying its sender's payload at the packet's measuring tick (`payloads`)."""

    tick: int
    t: float
    dt: float
    odometry: list[list[float]]  # per robot: distance, heading change over the last tick
    stimulus: dict[int, tuple[float, float]]
    offsets: list[int]
    packets: np.ndarray
    payloads: dict[int, list[Payload]]  # measuring tick -> every sender's payload

    @property
    def robots(self) -> int:
        return len(self.offsets) - 1

    def messages(self) -> dict[int, Rx]:
        """Every robot's Rx as a message."""
        pk = self.packets
        ages = (self.tick - pk["measured"]).tolist()
        cols = zip(pk["sender"].tolist(), pk["range"].tolist(), pk["bearing"].tolist(), pk["tick"].tolist(), ages,
                   strict=True)  # fmt: skip
        if len(self.payloads) == 1:
            ((k0, log),) = self.payloads.items()
            packets = [Packet(s, r, b, k0, log[s], g) for s, r, b, _, g in cols]
        else:
            logs = self.payloads
            packets = [Packet(s, r, b, k, logs[k][s], g) for s, r, b, k, g in cols]
        o, odo, stim, tick, t, dt = self.offsets, self.odometry, self.stimulus, self.tick, self.t, self.dt
        return {
            rid: Rx(rid, tick, t, dt, (odo[rid][0], odo[rid][1]), tuple(packets[o[rid] : o[rid + 1]]), stim.get(rid))
            for rid in range(len(o) - 1)
        }

    def encode(self) -> dict[int, bytes]:
        """Every robot's Rx wire bytes: `messages.encode_all(self.messages())`, written from the arrays."""
        pk = self.packets
        senders, ticks = pk["sender"], pk["tick"]
        payload_bytes = np.empty(len(pk), dtype=object)
        memo: dict[int, bytes] = {}
        for k, log in self.payloads.items():
            rows = np.flatnonzero(ticks == k) if len(self.payloads) > 1 else slice(None)
            table = np.empty(len(log), dtype=object)
            for s in np.unique(senders[rows]).tolist():
                p = log[s]
                b = memo.get(id(p))
                if b is None:
                    b = memo[id(p)] = encode_payload(p)
                table[s] = b
            payload_bytes[rows] = table[senders[rows]]
        heads = packet_heads(senders, pk["range"], pk["bearing"], ticks, self.tick - pk["measured"])
        return encode_rx_arrays(self.tick, self.t, self.dt, self.odometry, self.stimulus, self.offsets, heads,
                                payload_bytes.tolist())  # fmt: skip


@dataclass(frozen=True, slots=True)
class RxMessages:
    """Rx messages built one by one (tests, replays), with the same two views as `RxBatch`."""

    tick: int
    rx: dict[int, Rx]

    @property
    def robots(self) -> int:
        return len(self.rx)

    def messages(self) -> dict[int, Rx]:
        return self.rx

    def encode(self) -> dict[int, bytes]:
        return encode_all(self.rx)


def packet_heads(
    sender: np.ndarray, range_m: np.ndarray, bearing: np.ndarray, tick: np.ndarray, age: np.ndarray
) -> list[bytes]:
    """The wire head of each packet (sender, range, bearing, the sender's tick, age), one bytes object each."""
    m = len(sender)
    h = np.empty(m, dtype=PACKET_HEAD_DTYPE)
    h["array6"], h["t_sender"], h["t_range"], h["t_bearing"] = 0x96, 0xCE, 0xCB, 0xCB
    h["t_tick"], h["t_age"] = 0xCF, 0xCD
    h["sender"], h["range"], h["bearing"], h["tick"], h["age"] = sender, range_m, bearing, tick, age
    raw = h.tobytes()
    size = PACKET_HEAD_BYTES
    return [raw[k : k + size] for k in range(0, m * size, size)]


def encode_rx_arrays(
    tick: int,
    t: float,
    dt: float,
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
        out[rid] = join((rx_head(rid, tick, t, dt, odometry[rid], b - a), join(pieces[2 * a : 2 * b]),
                         rx_tail(stimulus.get(rid))))  # fmt: skip
    return out
