"""Every robot's Rx of one tick as arrays, and its wire form written from them (for the world).

The world senses thousands of packets a tick; building a Python object per packet only to encode it again
would cost more than the sensing. `RxBatch` keeps them as one record array and gives either the messages
(`messages()`) or every robot's wire bytes (`encode()`, one compiled loop): exactly the bytes
`messages.encode` gives for the same messages (tests check it). Only the world imports this module: it needs
numpy and numba, which robot processes never load.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit

from swarmsplit.bus_schema.messages import (
    PACKET_HEAD_BYTES,
    RX_FIXED_PARTS,
    Packet,
    Payload,
    Rx,
    Tx,
    View,
    encode_all,
    encode_payload,
)
from swarmsplit.bus_schema.platform import Platform

# one packet as the board measured it: who sent it, range and bearing as measured, the sender's tick (its
# payload's) and the tick the board measured range and bearing
PACKET_DTYPE = np.dtype(
    [("sender", np.int64), ("range", np.float64), ("bearing", np.float64), ("tick", np.int64), ("measured", np.int64)]
)


@dataclass(eq=False, slots=True)
class PayloadTable:
    """Every robot's broadcast of one tick, as the objects (`Payload`) or as columns, each made from the other when
    first asked for: the robots' own controllers read the objects, the batched controllers the columns, and
    neither pays for the other's form. Robot s's bearings are rows b_off[s]:b_off[s + 1] of b_id and b_val."""

    _objects: list[Payload] | None = None
    _columns: tuple[np.ndarray, ...] | None = None  # c, w, ax, ay, partner, b_off, b_id, b_val

    @classmethod
    def of(cls, payloads: Sequence[Payload]) -> PayloadTable:
        return cls(_objects=list(payloads))

    @classmethod
    def from_columns(cls, c: np.ndarray, w: np.ndarray, ax: np.ndarray, ay: np.ndarray, partner: np.ndarray,
                     b_off: np.ndarray, b_id: np.ndarray, b_val: np.ndarray) -> PayloadTable:  # fmt: skip
        return cls(_columns=(c, w, ax, ay, partner, b_off, b_id, b_val))

    def __len__(self) -> int:
        return len(self._objects) if self._objects is not None else len(self.columns()[0])

    def __getitem__(self, sender: int) -> Payload:
        return self.objects()[sender]

    def objects(self) -> list[Payload]:
        """Every robot's Payload (built once from the columns: the same floats, the bearings in their order)."""
        if self._objects is None:
            c, w, ax, ay, partner, b_off, b_id, b_val = self.columns()
            off, ids, vals = b_off.tolist(), b_id.tolist(), b_val.tolist()
            self._objects = [
                Payload(c=ci, w=wi, a=(xi, yi), bearings=tuple(zip(ids[off[s] : off[s + 1]], vals[off[s] : off[s + 1]],
                                                                  strict=True)), partner=pi)
                for s, (ci, wi, xi, yi, pi) in enumerate(zip(c.tolist(), w.tolist(), ax.tolist(), ay.tolist(),
                                                             partner.tolist(), strict=True))
            ]  # fmt: skip
        return self._objects

    def columns(self) -> tuple[np.ndarray, ...]:
        """c, w, ax, ay, partner (n each), b_off (n + 1), b_id, b_val: the columns (built once from the objects)."""
        if self._columns is None:
            objs = self._objects or []
            counts = np.fromiter((len(p.bearings) for p in objs), dtype=np.int64, count=len(objs))
            b_off = np.zeros(len(objs) + 1, dtype=np.int64)
            np.cumsum(counts, out=b_off[1:])
            flat = [e for p in objs for e in p.bearings]
            self._columns = (
                np.array([p.c for p in objs], dtype=np.float64),
                np.array([p.w for p in objs], dtype=np.float64),
                np.array([p.a[0] for p in objs], dtype=np.float64),
                np.array([p.a[1] for p in objs], dtype=np.float64),
                np.array([p.partner for p in objs], dtype=np.int64),
                b_off,
                np.array([e[0] for e in flat], dtype=np.int64),
                np.array([e[1] for e in flat], dtype=np.float64),
            )
        return self._columns

    def partners(self) -> list[int]:
        if self._objects is not None:
            return [p.partner for p in self._objects]
        return self.columns()[4].tolist()


@dataclass(eq=False, slots=True)
class TxBatch:
    """Every robot's Tx of one tick as columns (the batched controllers' answer): wheel commands and what each
    broadcasts. `messages()` gives the Tx one by one, as the robots' own controllers answer."""

    tick: int
    wheel_left_rpm: np.ndarray
    wheel_right_rpm: np.ndarray
    payloads: PayloadTable
    _messages: dict[int, Tx] | None = field(default=None)

    def messages(self) -> dict[int, Tx]:
        if self._messages is None:
            wl, wr = self.wheel_left_rpm.tolist(), self.wheel_right_rpm.tolist()
            self._messages = {
                i: Tx(robot_id=i, tick=self.tick, wheel_left_rpm=wl[i], wheel_right_rpm=wr[i], payload=p)
                for i, p in enumerate(self.payloads.objects())
            }
        return self._messages

    def items(self) -> Any:
        return self.messages().items()

    def __len__(self) -> int:
        return len(self.wheel_left_rpm)


@dataclass(frozen=True, slots=True)
class ViewColumns:
    """Robots' Views (bus_schema View: what each perceived and decided at a tick) as columns, a row per robot and
    tick: what the recording draws, from the batched controllers as they are or from the robots' View messages.
    Row k's neighbours are rows offsets[k]:offsets[k + 1] of `neighbours` (id, range, bearing, c_j, phi_ij or
    NaN, as View.neighbours); `terms` is View.terms (h, p, d, s and a of eq. 9-14, x and y of each)."""

    robot: np.ndarray  # int64 (k,)
    tick: np.ndarray  # int64 (k,)
    c_own: np.ndarray  # (k,)
    c_sent: np.ndarray  # (k,)
    leader: np.ndarray  # int64 (k,), -1 none
    terms: np.ndarray  # (k, 10)
    offsets: np.ndarray  # int64 (k + 1,)
    neighbours: np.ndarray  # (offsets[-1], 5)

    @staticmethod
    def of(views: Sequence[View]) -> ViewColumns:
        """The columns of View messages, in their order."""
        counts = np.array([len(v.neighbours) for v in views], dtype=np.int64)
        offsets = np.zeros(len(views) + 1, dtype=np.int64)
        np.cumsum(counts, out=offsets[1:])
        rows = [row for v in views for row in v.neighbours]
        return ViewColumns(
            np.array([v.robot_id for v in views], dtype=np.int64),
            np.array([v.tick for v in views], dtype=np.int64),
            np.array([v.c_own for v in views], dtype=np.float64),
            np.array([v.c_sent for v in views], dtype=np.float64),
            np.array([v.leader for v in views], dtype=np.int64),
            np.array([v.terms for v in views], dtype=np.float64).reshape(len(views), 10),
            offsets,
            np.array(rows, dtype=np.float64).reshape(len(rows), 5),
        )

    @staticmethod
    def concat(parts: Sequence[ViewColumns]) -> ViewColumns:
        """One table of several, their rows in order."""
        counts = np.concatenate([np.diff(p.offsets) for p in parts]) if parts else np.zeros(0, dtype=np.int64)
        offsets = np.zeros(len(counts) + 1, dtype=np.int64)
        np.cumsum(counts, out=offsets[1:])

        def cat(name: str, shape: tuple[int, ...], dtype: Any) -> np.ndarray:
            return np.concatenate([getattr(p, name) for p in parts]) if parts else np.zeros(shape, dtype=dtype)

        return ViewColumns(
            cat("robot", (0,), np.int64),
            cat("tick", (0,), np.int64),
            cat("c_own", (0,), np.float64),
            cat("c_sent", (0,), np.float64),
            cat("leader", (0,), np.int64),
            cat("terms", (0, 10), np.float64),
            offsets,
            cat("neighbours", (0, 5), np.float64),
        )

    def rows(self, keep: np.ndarray) -> ViewColumns:
        """The rows at the indexes `keep`, in that order, with their neighbours."""
        counts = np.diff(self.offsets)[keep]
        offsets = np.zeros(len(keep) + 1, dtype=np.int64)
        np.cumsum(counts, out=offsets[1:])
        # each kept row's neighbour rows: its own start, then counting up
        nb = np.repeat(self.offsets[:-1][keep] - offsets[:-1], counts) + np.arange(offsets[-1])
        return ViewColumns(
            self.robot[keep],
            self.tick[keep],
            self.c_own[keep],
            self.c_sent[keep],
            self.leader[keep],
            self.terms[keep],
            offsets,
            self.neighbours[nb],
        )

    def same(self, other: ViewColumns) -> bool:
        """Every column equal to the last bit (NaN where the other has NaN)."""
        return all(
            a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()
            for a, b in ((getattr(self, f), getattr(other, f)) for f in self.__slots__)
        )

    def __len__(self) -> int:
        return len(self.robot)


@dataclass(frozen=True, slots=True)
class RxBatch:
    """Every robot's Rx of one tick: robot r's packets are rows offsets[r]:offsets[r + 1] of `packets`
    (PACKET_DTYPE), each carrying its sender's payload at the packet's measuring tick (`payloads`)."""

    tick: int
    t: float
    dt: float
    platform: Platform  # every robot's body and wheels (the scenario's)
    odometry: list[list[float]]  # per robot: distance, heading change over the last tick
    stimulus: dict[int, tuple[float, float]]
    offsets: list[int]
    packets: np.ndarray
    payloads: dict[int, PayloadTable]  # measuring tick -> every sender's payload
    view: frozenset[int] = frozenset()  # the robots asked for this tick's View

    @property
    def robots(self) -> int:
        return len(self.offsets) - 1

    def messages(self) -> dict[int, Rx]:
        """Every robot's Rx as a message."""
        pk = self.packets
        ages = (self.tick - pk["measured"]).tolist()
        cols = zip(
            pk["sender"].tolist(), pk["range"].tolist(), pk["bearing"].tolist(), pk["tick"].tolist(), ages, strict=True
        )
        if len(self.payloads) == 1:
            ((k0, table),) = self.payloads.items()
            log = table.objects()
            packets = [Packet(s, r, b, k0, log[s], g) for s, r, b, _, g in cols]
        else:
            logs = {k: table.objects() for k, table in self.payloads.items()}
            packets = [Packet(s, r, b, k, logs[k][s], g) for s, r, b, k, g in cols]
        o, odo, stim, tick, t, dt, view, pf = (
            self.offsets,
            self.odometry,
            self.stimulus,
            self.tick,
            self.t,
            self.dt,
            self.view,
            self.platform,
        )
        return {
            rid: Rx(
                rid,
                tick,
                t,
                dt,
                pf,
                (odo[rid][0], odo[rid][1]),
                tuple(packets[o[rid] : o[rid + 1]]),
                stim.get(rid),
                rid in view,
            )
            for rid in range(len(o) - 1)
        }

    def encode(self) -> dict[int, bytes]:
        """Every robot's Rx wire bytes: `messages.encode_all(self.messages())`, written from the arrays. Each
        payload is packed once; one compiled loop writes every robot's message into one buffer."""
        pk = self.packets
        senders, ticks = pk["sender"], pk["tick"]
        n = len(self.offsets) - 1
        # one packed payload per (tick, sender) that a packet carries, and which of them each packet carries
        keys = ticks * (n + 1) + senders
        uniq, which = np.unique(keys, return_inverse=True)
        blobs = [encode_payload(self.payloads[int(k) // (n + 1)][int(k) % (n + 1)]) for k in uniq.tolist()]
        sizes = np.fromiter(map(len, blobs), dtype=np.int64, count=len(blobs))
        pay_off = np.zeros(len(blobs) + 1, dtype=np.int64)
        np.cumsum(sizes, out=pay_off[1:])
        pay = np.frombuffer(b"".join(blobs), dtype=np.uint8)
        odo = np.asarray(self.odometry, dtype=np.float64).reshape(n, 2)
        stim = np.zeros((n, 2))
        has_stim = np.zeros(n, dtype=np.bool_)
        for rid, v in self.stimulus.items():
            stim[rid], has_stim[rid] = v, True
        asked = np.zeros(n, dtype=np.bool_)
        asked[list(self.view)] = True
        col = np.ascontiguousarray
        pf = np.asarray(self.platform, dtype=np.float64)
        buf, at = write_rx(
            self.tick,
            self.t,
            self.dt,
            pf,
            odo,
            np.asarray(self.offsets, dtype=np.int64),
            col(senders),
            col(pk["range"]),
            col(pk["bearing"]),
            col(ticks),
            self.tick - pk["measured"],
            which.astype(np.int64),
            pay,
            pay_off,
            stim,
            has_stim,
            asked,
            _KEYS,
        )
        at = at.tolist()
        return {rid: buf[at[rid] : at[rid + 1]].tobytes() for rid in range(n)}  # one copy of each message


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


_KEYS = np.frombuffer(b"".join(RX_FIXED_PARTS), dtype=np.uint8)
KEY_HEAD, KEY_TICK, KEY_T, KEY_DT, KEY_PF, KEY_ODO, KEY_PK, KEY_STIM, KEY_VW = np.cumsum(
    [len(p) for p in RX_FIXED_PARTS]
).tolist()
PACKET_HEAD_BYTES_MAX = PACKET_HEAD_BYTES  # every packet head is fixed-width


@njit(cache=True, inline="always")
def _uint(out, at, v):  # pragma: no cover - compiled
    """msgpack's shortest encoding of a non-negative int."""
    if v < 0x80:
        out[at] = v
        return at + 1
    if v < 0x100:
        out[at], out[at + 1] = 0xCC, v
        return at + 2
    width, tag = (2, 0xCD) if v < 0x10000 else ((4, 0xCE) if v < 0x100000000 else (8, 0xCF))
    out[at] = tag
    for k in range(width):
        out[at + 1 + k] = (v >> (8 * (width - 1 - k))) & 0xFF
    return at + 1 + width


@njit(cache=True, inline="always")
def _f64(out, at, x, f, u):  # pragma: no cover - compiled
    """0xCB and the float64, big-endian (`f` a one-element float64 array, `u` the same memory as uint64)."""
    f[0] = x
    v = u[0]
    out[at] = 0xCB
    for k in range(8):
        out[at + 8 - k] = v & np.uint64(0xFF)
        v >>= np.uint64(8)
    return at + 9


@njit(cache=True, inline="always")
def _copy(out, at, src, lo, hi):  # pragma: no cover - compiled
    out[at : at + hi - lo] = src[lo:hi]
    return at + hi - lo


@njit(cache=True)
def write_rx(
    tick, t, dt, pf, odo, offsets, sender, rng, brg, ptick, age, which, pay, pay_off, stim, has_stim, view, keys
):  # pragma: no cover - compiled
    """Every robot's Rx bytes into one buffer; robot r's message is buf[at[r]:at[r + 1]]. The bytes are
    `messages._rx_bytes`' (tests/unit/test_schema.py checks it): the map head and keys from `keys`
    (`messages.RX_FIXED_PARTS`), each packet's fixed-width head, then the bytes of the payload it carries."""
    n = len(offsets) - 1
    size = 0
    # an upper bound on every message: the fixed parts, then its values at their widest (id 5, tick 9, t 9, dt 9,
    # platform 27, odometry 18, packet count 5, stimulus 19, view 1: 102 bytes), each packet and its payload
    for r in range(n):
        size += keys.shape[0] + 128
        for q in range(offsets[r], offsets[r + 1]):
            size += PACKET_HEAD_BYTES_MAX + pay_off[which[q] + 1] - pay_off[which[q]]
    out = np.empty(size, np.uint8)
    at = np.empty(n + 1, np.int64)
    f = np.empty(1, np.float64)
    u = f.view(np.uint64)
    w = 0
    for r in range(n):
        at[r] = w
        w = _copy(out, w, keys, 0, KEY_HEAD)  # {"v": 5, "k": "rx", "id":
        w = _uint(out, w, r)
        w = _copy(out, w, keys, KEY_HEAD, KEY_TICK)  # "tick":
        w = _uint(out, w, tick)
        w = _copy(out, w, keys, KEY_TICK, KEY_T)  # "t":
        w = _f64(out, w, t, f, u)
        w = _copy(out, w, keys, KEY_T, KEY_DT)  # "dt":
        w = _f64(out, w, dt, f, u)
        w = _copy(out, w, keys, KEY_DT, KEY_PF)  # "pf": [
        for k in range(3):
            w = _f64(out, w, pf[k], f, u)
        w = _copy(out, w, keys, KEY_PF, KEY_ODO)  # "odo": [
        w = _f64(out, w, odo[r, 0], f, u)
        w = _f64(out, w, odo[r, 1], f, u)
        w = _copy(out, w, keys, KEY_ODO, KEY_PK)  # "pk":
        count = offsets[r + 1] - offsets[r]
        if count <= 15:
            out[w] = 0x90 | count
            w += 1
        elif count <= 0xFFFF:
            out[w], out[w + 1], out[w + 2] = 0xDC, count >> 8, count & 0xFF
            w += 3
        else:
            out[w] = 0xDD
            for k in range(4):
                out[w + 1 + k] = (count >> (8 * (3 - k))) & 0xFF
            w += 5
        for q in range(offsets[r], offsets[r + 1]):
            out[w], out[w + 1] = 0x96, 0xCE  # [sender uint32, range, bearing, tick uint64, age uint16, payload]
            for k in range(4):
                out[w + 2 + k] = (sender[q] >> (8 * (3 - k))) & 0xFF
            w = _f64(out, w + 6, rng[q], f, u)
            w = _f64(out, w, brg[q], f, u)
            out[w] = 0xCF
            for k in range(8):
                out[w + 1 + k] = (ptick[q] >> (8 * (7 - k))) & 0xFF
            out[w + 9], out[w + 10], out[w + 11] = 0xCD, (age[q] >> 8) & 0xFF, age[q] & 0xFF
            w = _copy(out, w + 12, pay, pay_off[which[q]], pay_off[which[q] + 1])
        w = _copy(out, w, keys, KEY_PK, KEY_STIM)  # "stim":
        if has_stim[r]:
            out[w] = 0x92
            w = _f64(out, w + 1, stim[r, 0], f, u)
            w = _f64(out, w, stim[r, 1], f, u)
        else:
            out[w] = 0xC0
            w += 1
        w = _copy(out, w, keys, KEY_STIM, KEY_VW)  # "vw":
        out[w] = 0xC3 if view[r] else 0xC2
        w += 1
    at[n] = w
    return out[:w], at
