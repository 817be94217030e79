"""Typed bus messages and their MessagePack wire form.

`encode` turns a message into bytes; `decode_rx`, `decode_tx`, `decode_view` and `decode_control` turn bytes
back into a message or raise `SchemaError` naming the offending field. A decoder never raises
anything else, whatever the bytes: receivers count the rejection and carry on.

Wire form (short keys keep packets small):

    Payload  {"c": turn rate >= 0, "w": commanded turn rate, "a": [x, y] control vector (body frame),
              "b": bin, one 12-byte record per neighbour heard: uint32 id, float64 bearing (little-endian),
              "l": paired neighbour id or -1}
    Packet   [sender, range_m, bearing_rad, sender_tick, age_ticks, Payload]
    Rx       {"v", "k": "rx", "id", "tick", "t", "dt": control period s, "pf": [body radius, wheel base,
              wheel radius] m, "odo": [distance_m, dtheta_rad], "pk": [Packet...], "stim": [x, y] | None,
              "vw": bool (send a View this tick)}
    Tx       {"v", "k": "tx", "id", "tick", "wl": rpm, "wr": rpm, "p": Payload}
    View     {"v", "k": "vw", "id", "tick", "c", "cs", "l", "t": [10 floats], "nb": bin, one 20-byte record per
              neighbour: uint32 id, float32 range, bearing, c_j, phi_ij (NaN: unknown)}
    Control  {"v", "k": "ctl", "cmd": "end", "reason": str}
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass, field
from itertools import chain
from typing import Any, NamedTuple, cast

import msgpack  # type: ignore[import-untyped, import-not-found]  # without stubs; absent from an isolated build

from swarmsplit.bus_schema.platform import Platform

SCHEMA_VERSION = 5  # 2: bearings as one binary block; 4: "dt" in every Rx, a packet's age; 5: "pf", the platform

MAX_MESSAGE_BYTES = 1 << 20
MAX_PACKETS = 4096
MAX_BEARINGS = 4096
MAX_ROBOT_ID = 1_000_000
MAX_TICK = 1 << 40
MAX_AGE = 0xFFFF  # a packet's age travels as a uint16
MAX_ABS_VALUE = 1e9
MAX_REASON_CHARS = 256
MIN_DT, MAX_DT = 1e-3, 1.0  # the control period's bounds, as the scenario validates them
MAX_PLATFORM_M = 10.0  # a robot's body radius, wheel base and wheel radius are within (0, this] m
CONTROL_COMMANDS = ("end",)


class SchemaError(ValueError):
    """A message that does not follow the schema; the message names the field."""


class Payload(NamedTuple):
    """What a robot broadcasts over IR: what its neighbours learn about it.

    Payload and Packet are named tuples, not dataclasses: an Rx decodes a dozen of each every tick, and a
    tuple is built in a third of the time of a frozen dataclass while staying just as immutable."""

    c: float = 0.0  # own turn rate |dtheta| / dt from odometry (eq. 7)
    w: float = 0.0  # own commanded angular velocity for the coming tick, rad/s (signed)
    a: tuple[float, float] = (1.0, 0.0)  # own control vector a_i (eq. 9), body frame
    # (neighbour id, bearing at which it was received); in a decoded Rx, the receiver's own alone (decode_rx)
    bearings: tuple[tuple[int, float], ...] = ()
    partner: int = -1  # paired neighbour l_i, -1 for none

    def bearing_of(self, robot_id: int) -> float | None:
        for rid, b in self.bearings:
            if rid == robot_id:
                return b
        return None


class Packet(NamedTuple):
    """One IR message as robot i's range-and-bearing board decoded it."""

    sender: int
    range_m: float
    bearing: float  # rad, in the receiver's body frame
    tick: int  # the sender's tick: the tick at which it broadcast this payload
    payload: Payload
    age: int = 0  # ticks since the board measured range and bearing (channel.measure_at: 0 when on arrival)


@dataclass(frozen=True, slots=True)
class Rx:
    """World -> robot i, once per tick: everything robot i senses."""

    robot_id: int
    tick: int
    t: float
    dt: float  # the control period: the scenario's, the one owner of it (eq. 7 divides by it)
    platform: Platform  # the robot's body and wheels: the scenario's (eq. 12 and eq. 17-18 need them)
    odometry: tuple[float, float]  # (distance travelled, heading change) over the last tick
    packets: tuple[Packet, ...] = ()
    stimulus: tuple[float, float] | None = None  # a^e_i in the body frame when g_i = 1
    view: bool = False  # the world asks for this tick's View (its recording shows what the robot perceived)


@dataclass(frozen=True, slots=True)
class Tx:
    """Robot i -> world, once per tick: the wheel command and the payload to broadcast."""

    robot_id: int
    tick: int
    wheel_left_rpm: float
    wheel_right_rpm: float
    payload: Payload = field(default_factory=Payload)


@dataclass(frozen=True, slots=True)
class View:
    """Robot i -> world after its Tx, when its Rx asked: what it perceived and decided this tick (body frame),
    for the recording alone (the world never steers by it)."""

    robot_id: int
    tick: int
    c_own: float  # own turn rate (eq. 7)
    c_sent: float  # the intensity it broadcast
    leader: int  # -1: none
    terms: tuple[float, ...]  # h, p, d, s and a (eq. 9-14), x and y of each: 10 numbers
    neighbours: tuple[tuple[int, float, float, float, float], ...] = ()  # id, range, bearing, c_j, phi_ij or NaN


@dataclass(frozen=True, slots=True)
class Control:
    """World -> every process of the run."""

    cmd: str
    reason: str = ""


# --------------------------------------------------------------------------- encoding


_BEARING = struct.Struct("<Id")
_BEARING_STRUCTS: dict[int, struct.Struct] = {}


def _bearings_struct(n: int) -> struct.Struct:
    s = _BEARING_STRUCTS.get(n)
    if s is None:
        s = struct.Struct("<" + "Id" * n)
        if n <= 512:  # an Rx's records together (decode_rx) are a few hundred at N = 50; a few MB at most
            _BEARING_STRUCTS[n] = s
    return s


def _bearings_bin(bearings: Any) -> bytes:  # Any: a caller may hand numpy scalars or a float id, coerced below
    pack = _bearings_struct(len(bearings)).pack
    try:
        return pack(*chain.from_iterable(bearings))  # ints and floats as they are: packed in C
    except struct.error:  # ids or bearings of other types (e.g. a float id): coerced, as always
        coerced: list[Any] = []
        for i, b in bearings:
            coerced.append(int(i))
            coerced.append(float(b))
        return pack(*coerced)


def _payload_wire(p: Payload) -> dict[str, Any]:
    return {
        "c": float(p.c),
        "w": float(p.w),
        "a": [float(p.a[0]), float(p.a[1])],
        "b": _bearings_bin(p.bearings),
        "l": int(p.partner),
    }


_PACK = msgpack.Packer(use_bin_type=True).pack


def _rx_bytes(msg: Rx, payload_bytes: Any) -> bytes:
    """An Rx on the wire, assembled from pieces: each relayed payload is packed once (`payload_bytes`) and
    copied into every Rx that carries it. What msgpack makes of the map

        {"v", "k": "rx", "id", "tick", "t", "dt", "odo": [d, dtheta],
         "pk": [[sender, range, bearing, tick, age, payload]...], "stim": [x, y] | None, "vw": bool}

    except that a packet's sender and tick are always packed as uint32 and uint64 (fixed-width packet heads,
    which the world writes for thousands of packets at once: `packet_heads`); tests/unit/test_schema.py checks
    that msgpack reads back exactly that map."""
    packets = msg.packets
    parts = [rx_head(msg.robot_id, msg.tick, msg.t, msg.dt, msg.platform, msg.odometry, len(packets))]
    head = _PACKET_HEAD.pack
    for p in packets:
        parts.append(head(0x96, 0xCE, p.sender, 0xCB, p.range_m, 0xCB, p.bearing, 0xCF, p.tick, 0xCD, p.age))
        parts.append(payload_bytes(p.payload))
    parts.append(rx_tail(msg.stimulus, msg.view))
    return b"".join(parts)


def rx_head(
    robot_id: int, tick: int, t: float, dt: float, platform: Sequence[float], odometry: Sequence[float], n_packets: int
) -> bytes:
    """The bytes of an Rx up to its first packet (for encoders that write the packets themselves)."""
    odo = _PACK([float(odometry[0]), float(odometry[1])])
    pf = _PACK([float(x) for x in platform])
    return b"".join(
        (
            _RX_HEAD,
            _PACK(int(robot_id)),
            _K_TICK,
            _PACK(int(tick)),
            _K_T,
            _PACK(float(t)),
            _K_DT,
            _PACK(float(dt)),
            _K_PF,
            pf,
            _K_ODO,
            odo,
            _K_PK,
            _array_header(n_packets),
        )
    )


def rx_tail(stimulus: tuple[float, float] | None, view: bool = False) -> bytes:
    """The bytes of an Rx after its last packet."""
    stim = _PACK(None if stimulus is None else [float(stimulus[0]), float(stimulus[1])])
    return b"".join((_K_STIM, stim, _K_VW, b"\xc3" if view else b"\xc2"))


# A packet's head on the wire: fixarray of 6, then uint32 sender, float64 range, float64 bearing, uint64 tick,
# uint16 age (big-endian, as msgpack writes them); its payload follows. `bus_schema.rx_batch` writes the same bytes
# from numpy arrays.
_PACKET_HEAD = struct.Struct(">BBIBdBdBQBH")
PACKET_HEAD_BYTES = _PACKET_HEAD.size


# a payload's map up to its bearings' bin header: {"c": f64, "w": f64, "a": [f64, f64], "b": ... as msgpack writes it
_PAYLOAD_HEAD = struct.Struct(">4sd3sd4sdBd2s")


def encode_payload(p: Payload) -> bytes:
    """Wire bytes of a payload as it appears inside an Rx packet or a Tx: msgpack's bytes for the map of
    `_payload_wire`, assembled from fixed-width pieces (a payload is packed for every robot every tick)."""
    block = _bearings_bin(p.bearings)
    n = len(block)
    head = _PAYLOAD_HEAD.pack(
        b"\x85\xa1c\xcb",
        float(p.c),
        b"\xa1w\xcb",
        float(p.w),
        b"\xa1a\x92\xcb",
        float(p.a[0]),
        0xCB,
        float(p.a[1]),
        b"\xa1b",
    )
    size = (
        bytes((0xC4, n))
        if n < 0x100
        else (b"\xc5" + n.to_bytes(2, "big") if n < 0x10000 else b"\xc6" + n.to_bytes(4, "big"))
    )
    return b"".join((head, size, block, b"\xa1l", _PACK(int(p.partner))))


def _array_header(n: int) -> bytes:
    if n <= 15:
        return bytes((0x90 | n,))
    if n <= 0xFFFF:
        return b"\xdc" + n.to_bytes(2, "big")
    return b"\xdd" + n.to_bytes(4, "big")


_RX_HEAD = b"\x8b" + _PACK("v") + _PACK(SCHEMA_VERSION) + _PACK("k") + _PACK("rx") + _PACK("id")
_K_TICK, _K_T, _K_DT, _K_PF, _K_ODO, _K_PK, _K_STIM, _K_VW = (
    _PACK(k) for k in ("tick", "t", "dt", "pf", "odo", "pk", "stim", "vw")
)
# the fixed bytes of an Rx between its values, in order: up to the id, the tick, t, dt, the platform's three, the
# odometry pair, the packets, the stimulus, the view flag (an encoder that writes the values itself lays these
# around them)
RX_FIXED_PARTS = (_RX_HEAD, _K_TICK, _K_T, _K_DT, _K_PF + b"\x93", _K_ODO + b"\x92", _K_PK, _K_STIM, _K_VW)


def _wire(msg: Tx | Control | View) -> dict[str, Any]:
    if isinstance(msg, Tx):
        return {
            "v": SCHEMA_VERSION,
            "k": "tx",
            "id": int(msg.robot_id),
            "tick": int(msg.tick),
            "wl": float(msg.wheel_left_rpm),
            "wr": float(msg.wheel_right_rpm),
            "p": _payload_wire(msg.payload),
        }
    if isinstance(msg, Control):
        return {"v": SCHEMA_VERSION, "k": "ctl", "cmd": str(msg.cmd), "reason": str(msg.reason)}
    if isinstance(msg, View):
        nb = b"".join(_VIEW_RECORD.pack(int(i), r, b, c, ph) for i, r, b, c, ph in msg.neighbours)
        return {
            "v": SCHEMA_VERSION,
            "k": "vw",
            "id": int(msg.robot_id),
            "tick": int(msg.tick),
            "c": float(msg.c_own),
            "cs": float(msg.c_sent),
            "l": int(msg.leader),
            "t": [float(x) for x in msg.terms],
            "nb": nb,
        }
    raise TypeError(f"not a bus message: {type(msg).__name__}")


_VIEW_RECORD = struct.Struct("<Iffff")


_TX_HEAD = b"\x87" + _PACK("v") + _PACK(SCHEMA_VERSION) + _PACK("k") + _PACK("tx") + _PACK("id")
_K_WL, _K_WR, _K_P = _PACK("wl"), _PACK("wr"), _PACK("p")
_F64 = struct.Struct(">Bd")


def encode(msg: Rx | Tx | Control | View) -> bytes:
    """Wire bytes of a message (msgpack's bytes of its map, `_wire`; a robot sends a Tx every tick, so that one
    is assembled from pieces)."""
    if isinstance(msg, Rx):
        return _rx_bytes(msg, encode_payload)
    if isinstance(msg, Tx):
        return b"".join(
            (
                _TX_HEAD,
                _PACK(int(msg.robot_id)),
                _K_TICK,
                _PACK(int(msg.tick)),
                _K_WL,
                _F64.pack(0xCB, float(msg.wheel_left_rpm)),
                _K_WR,
                _F64.pack(0xCB, float(msg.wheel_right_rpm)),
                _K_P,
                encode_payload(msg.payload),
            )
        )
    return msgpack.packb(_wire(msg), use_bin_type=True)


def encode_all(msgs: dict[int, Rx]) -> dict[int, bytes]:
    """Wire bytes of many Rx at once (the same bytes as `encode`): a payload relayed to several receivers
    is packed once and copied."""
    memo: dict[int, bytes] = {}

    def payload_bytes(p: Payload) -> bytes:
        b = memo.get(id(p))
        if b is None:
            b = memo[id(p)] = encode_payload(p)
        return b

    return {k: _rx_bytes(m, payload_bytes) for k, m in msgs.items()}


# --------------------------------------------------------------------------- decoding


def _int(v: Any, name: str, lo: int = 0, hi: int = MAX_TICK) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise SchemaError(f"{name}: expected an integer, got {type(v).__name__}")
    if not lo <= v <= hi:
        raise SchemaError(f"{name}: {v} outside [{lo}, {hi}]")
    return v


def _float(v: Any, name: str, lo: float = -MAX_ABS_VALUE, hi: float = MAX_ABS_VALUE) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise SchemaError(f"{name}: expected a number, got {type(v).__name__}")
    f = float(v)
    if not math.isfinite(f):
        raise SchemaError(f"{name}: not finite ({f})")
    if not lo <= f <= hi:
        raise SchemaError(f"{name}: {f} outside [{lo}, {hi}]")
    return f


def _list(v: Any, name: str, max_len: int, exact: int | None = None) -> list[Any]:
    if not isinstance(v, list):
        raise SchemaError(f"{name}: expected a list, got {type(v).__name__}")
    if exact is not None and len(v) != exact:
        raise SchemaError(f"{name}: expected {exact} items, got {len(v)}")
    if len(v) > max_len:
        raise SchemaError(f"{name}: {len(v)} items, more than the limit {max_len}")
    return v


def _vec2(v: Any, name: str) -> tuple[float, float]:
    lst = _list(v, name, 2, exact=2)
    return (_float(lst[0], f"{name}[0]"), _float(lst[1], f"{name}[1]"))


def _map(v: Any, name: str, required: tuple[str, ...]) -> dict[str, Any]:
    if not isinstance(v, dict):
        raise SchemaError(f"{name}: expected a map, got {type(v).__name__}")
    for key in required:
        if key not in v:
            raise SchemaError(f"{name}.{key}: missing")
    extra = set(v) - set(required)
    if extra:
        raise SchemaError(f"{name}: unknown field(s) {sorted(map(str, extra))}")
    return v


_ANGLE = 4 * math.pi  # bound on any angle on the wire; honest encoders send (-pi, pi]


class _Invalid(Exception):
    """Raised by the fast path; the checked path then says exactly what is wrong."""


_NUM = (float, int)


def bearings_of_bin(b: bytes, own: int = -1) -> tuple[tuple[int, float], ...] | str:
    """The (id, bearing) records of a payload's "b", or what is wrong with them. Checked with C-level
    builtins over the whole block (min, max, sum), not item by item. With `own` (a robot id), only that
    robot's record (the first, as `Payload.bearing_of` reads it), or none: all of the block is checked."""
    n, rest = divmod(len(b), _BEARING.size)
    if rest:
        return f"{len(b)} bytes, not a whole number of {_BEARING.size}-byte (id, bearing) records"
    if n > MAX_BEARINGS:
        return f"{n} records, more than the limit {MAX_BEARINGS}"
    if n == 0:
        return ()
    flat = _bearings_struct(n).unpack(b)
    ids, values = flat[0::2], flat[1::2]
    if max(ids) > MAX_ROBOT_ID:
        return f"record {ids.index(max(ids))}: id {max(ids)} above {MAX_ROBOT_ID}"
    lo, hi = min(values), max(values)
    # an infinity shows as min or max; only NaN can pass both range checks, and it makes the sum NaN
    # (the sum of at most MAX_BEARINGS values within 4 pi cannot overflow)
    if not (lo >= -_ANGLE and hi <= _ANGLE) or math.isnan(math.fsum(values)):
        bad = next(k for k, x in enumerate(values) if not -_ANGLE <= x <= _ANGLE)
        return f"record {bad}: bearing {values[bad]} not a finite angle in [-4 pi, 4 pi]"
    if own >= 0:
        try:
            return ((own, values[ids.index(own)]),)
        except ValueError:
            return ()
    return tuple(zip(ids, values, strict=True))


_OWN_ID = struct.Struct("<I")  # a record's id, as _BEARING packs it
_RECORD_BEARING = struct.Struct("<d")  # and its bearing, 4 bytes further


def own_bearings(items: list[Any], own: int) -> list[tuple[tuple[int, float], ...]] | None:
    """Of each packet's bearing block (an Rx's "pk"), robot `own`'s record (the first, as `Payload.bearing_of`
    reads it) or none: all a receiver reads of the bearings its neighbours heard (eq. 3's beta_ji). Each
    block's shape is checked and the record read is (a finite angle); the others are not read, so not checked
    here (the world checked every record when it decoded each robot's Tx). Found with bytes.find, not by
    unpacking every record. None when a packet is not well formed: the per-packet path then says which."""
    pattern, size = _OWN_ID.pack(own), _BEARING.size
    out: list[tuple[tuple[int, float], ...]] = []
    for item in items:
        if type(item) is not list or len(item) != 6 or type(item[5]) is not dict:
            return None
        b = item[5].get("b")
        if type(b) is not bytes or len(b) % size or len(b) > size * MAX_BEARINGS:
            return None
        k = b.find(pattern)
        while k > 0 and k % size:  # the id's bytes inside another record, not at one's start: look further
            k = b.find(pattern, k + 1)
        if k < 0:
            out.append(())
            continue
        x = _RECORD_BEARING.unpack_from(b, k + 4)[0]
        if not -_ANGLE <= x <= _ANGLE:  # NaN fails too
            return None
        out.append(((own, x),))
    return out


def _payload_fast(v: Any, own: int = -1, mine: tuple[tuple[int, float], ...] | None = None) -> Payload:
    """A payload from its wire map, or _Invalid; `mine`: its bearings as `own_bearings` found them."""
    # five entries, each of the five keys present (a missing one reads None and fails its type check)
    if type(v) is not dict or len(v) != 5:
        raise _Invalid
    a: Any = v.get("a")
    b: Any = v.get("b")
    lid: Any = v.get("l")
    if type(a) is not list or len(a) != 2 or type(b) is not bytes:
        raise _Invalid
    if type(lid) is not int or not -1 <= lid <= MAX_ROBOT_ID:
        raise _Invalid
    bearings = bearings_of_bin(b, own) if mine is None else mine
    if type(bearings) is str:
        raise _Invalid
    c: Any = v.get("c")
    w: Any = v.get("w")
    a0, a1 = a
    m = MAX_ABS_VALUE  # the checks of _num, inlined: this runs for every packet of every Rx
    if (
        type(c) not in _NUM
        or not 0.0 <= c <= m
        or type(w) not in _NUM
        or not -m <= w <= m
        or type(a0) not in _NUM
        or not -m <= a0 <= m
        or type(a1) not in _NUM
        or not -m <= a1 <= m
    ):
        raise _Invalid
    # tuple.__new__: a named tuple built without its Python-level __new__ (a third of the time; the same tuple)
    return cast(Payload, tuple.__new__(Payload, (float(c), float(w), (float(a0), float(a1)), bearings, lid)))


def _payload(v: Any, name: str, own: int = -1) -> Payload:
    try:
        return _payload_fast(v, own)
    except _Invalid:
        return _payload_checked(v, name, own)


def _payload_checked(v: Any, name: str, own: int = -1) -> Payload:
    """The validating decoder that names the offending field (the slow path)."""
    m = _map(v, name, ("c", "w", "a", "b", "l"))
    if not isinstance(m["b"], bytes):
        raise SchemaError(f"{name}.b: expected bytes (12-byte id, bearing records), got {type(m['b']).__name__}")
    bearings = bearings_of_bin(m["b"], own)
    if isinstance(bearings, str):
        raise SchemaError(f"{name}.b: {bearings}")
    return Payload(
        c=_float(m["c"], f"{name}.c", 0.0),
        w=_float(m["w"], f"{name}.w"),
        a=_vec2(m["a"], f"{name}.a"),
        bearings=bearings,
        partner=_int(m["l"], f"{name}.l", -1, MAX_ROBOT_ID),
    )


def _unpack(data: Any, kind: str, required: tuple[str, ...]) -> dict[str, Any]:
    if not isinstance(data, bytes | bytearray | memoryview):
        raise SchemaError(f"{kind}: expected bytes, got {type(data).__name__}")
    if len(data) > MAX_MESSAGE_BYTES:
        raise SchemaError(f"{kind}: {len(data)} bytes, more than the limit {MAX_MESSAGE_BYTES}")
    try:
        obj = msgpack.unpackb(
            bytes(data),
            raw=False,
            strict_map_key=True,
            max_str_len=MAX_MESSAGE_BYTES,
            max_bin_len=MAX_MESSAGE_BYTES,
            max_array_len=MAX_PACKETS * 8,
            max_map_len=64,
        )
    except Exception as exc:  # msgpack raises several types, all mean "not a message"
        raise SchemaError(f"{kind}: not valid MessagePack ({type(exc).__name__}: {exc})") from None
    if not isinstance(obj, dict):
        raise SchemaError(f"{kind}: expected a map at top level, got {type(obj).__name__}")
    if "v" not in obj:
        raise SchemaError(f"{kind}.v: missing")
    if obj["v"] != SCHEMA_VERSION or isinstance(obj["v"], bool):
        raise SchemaError(f"{kind}.v: unknown schema version {obj['v']!r} (this build speaks {SCHEMA_VERSION})")
    if obj.get("k") != kind:
        raise SchemaError(f"{kind}.k: expected {kind!r}, got {obj.get('k')!r}")
    return _map(obj, kind, ("v", "k", *required))


def _packet_fast(item: Any, own: int, mine: tuple[tuple[int, float], ...] | None) -> Packet:
    if type(item) is not list or len(item) != 6:
        raise _Invalid
    sender, rng, brg, tick, age, payload = item
    if (
        type(sender) is not int
        or not 0 <= sender <= MAX_ROBOT_ID
        or type(tick) is not int
        or not 0 <= tick <= MAX_TICK
        or type(rng) not in _NUM
        or not 0.0 <= rng <= MAX_ABS_VALUE
        or type(brg) not in _NUM
        or not -_ANGLE <= brg <= _ANGLE
        or type(age) is not int
        or not 0 <= age <= MAX_AGE
    ):
        raise _Invalid
    payload = _payload_fast(payload, own, mine)
    return cast(Packet, tuple.__new__(Packet, (sender, float(rng), float(brg), tick, payload, age)))


def _packet_checked(item: Any, n: int, own: int) -> Packet:
    pk = _list(item, f"rx.pk[{n}]", 6, exact=6)
    return Packet(
        sender=_int(pk[0], f"rx.pk[{n}].sender", 0, MAX_ROBOT_ID),
        range_m=_float(pk[1], f"rx.pk[{n}].range", 0.0),
        bearing=_float(pk[2], f"rx.pk[{n}].bearing", -_ANGLE, _ANGLE),
        tick=_int(pk[3], f"rx.pk[{n}].tick"),
        age=_int(pk[4], f"rx.pk[{n}].age", 0, MAX_AGE),
        payload=_payload(pk[5], f"rx.pk[{n}].payload", own),
    )


def decode_rx(data: bytes) -> Rx:
    """Bytes -> Rx, or SchemaError naming the field. Each packet's payload keeps, of the bearings its sender
    heard, only the receiver's own (the one its controller reads: eq. 3's beta_ji; `own_bearings`)."""
    m = _unpack(data, "rx", ("id", "tick", "t", "dt", "pf", "odo", "pk", "stim", "vw"))
    own = _int(m["id"], "rx.id", 0, MAX_ROBOT_ID)
    items = _list(m["pk"], "rx.pk", MAX_PACKETS)
    mine = own_bearings(items, own)
    packets = []
    for n, item in enumerate(items):
        try:
            if mine is None:
                raise _Invalid
            packets.append(_packet_fast(item, own, mine[n]))
        except _Invalid:
            packets.append(_packet_checked(item, n, own))
    stim = None if m["stim"] is None else _vec2(m["stim"], "rx.stim")
    return Rx(
        robot_id=own,
        tick=_int(m["tick"], "rx.tick"),
        t=_float(m["t"], "rx.t", 0.0),
        dt=_float(m["dt"], "rx.dt", MIN_DT, MAX_DT),
        platform=_platform(m["pf"]),
        odometry=_vec2(m["odo"], "rx.odo"),
        packets=tuple(packets),
        stimulus=stim,
        view=_bool(m["vw"], "rx.vw"),
    )


def decode_tx(data: bytes) -> Tx:
    """Bytes -> Tx, or SchemaError naming the field."""
    m = _unpack(data, "tx", ("id", "tick", "wl", "wr", "p"))
    return Tx(
        robot_id=_int(m["id"], "tx.id", 0, MAX_ROBOT_ID),
        tick=_int(m["tick"], "tx.tick"),
        wheel_left_rpm=_float(m["wl"], "tx.wl"),
        wheel_right_rpm=_float(m["wr"], "tx.wr"),
        payload=_payload(m["p"], "tx.p"),
    )


def decode_view(data: bytes) -> View:
    """Bytes -> View, or SchemaError naming the field."""
    m = _unpack(data, "vw", ("id", "tick", "c", "cs", "l", "t", "nb"))
    terms = _list(m["t"], "vw.t", 10, exact=10)
    nb = m["nb"]
    if not isinstance(nb, bytes) or len(nb) % _VIEW_RECORD.size or len(nb) // _VIEW_RECORD.size > MAX_BEARINGS:
        raise SchemaError(f"vw.nb: expected whole {_VIEW_RECORD.size}-byte records, at most {MAX_BEARINGS}")
    records = list(_VIEW_RECORD.iter_unpack(nb))
    for k, (rid, rng, brg, c, phi) in enumerate(records):
        if rid > MAX_ROBOT_ID or not all(math.isfinite(x) and abs(x) <= MAX_ABS_VALUE for x in (rng, brg, c)):
            raise SchemaError(f"vw.nb: record {k}: an id above {MAX_ROBOT_ID} or a range, bearing or c not finite")
        if not (math.isnan(phi) or abs(phi) <= _ANGLE):
            raise SchemaError(f"vw.nb: record {k}: phi {phi} is neither an angle nor NaN (unknown)")
    return View(
        robot_id=_int(m["id"], "vw.id", 0, MAX_ROBOT_ID),
        tick=_int(m["tick"], "vw.tick"),
        c_own=_float(m["c"], "vw.c"),
        c_sent=_float(m["cs"], "vw.cs"),
        leader=_int(m["l"], "vw.l", -1, MAX_ROBOT_ID),
        terms=tuple(_float(x, f"vw.t[{k}]") for k, x in enumerate(terms)),
        neighbours=tuple(records),
    )


def _platform(v: Any) -> Platform:
    values = _list(v, "rx.pf", 3, exact=3)
    r, wb, wr = (_float(x, f"rx.pf[{k}]", 0.0, MAX_PLATFORM_M) for k, x in enumerate(values))
    if min(r, wb, wr) <= 0.0:
        raise SchemaError("rx.pf: the body radius, wheel base and wheel radius must be positive")
    return Platform(r, wb, wr)


def _bool(v: Any, name: str) -> bool:
    if not isinstance(v, bool):
        raise SchemaError(f"{name}: expected true or false, got {type(v).__name__}")
    return v


def decode_control(data: bytes) -> Control:
    """Bytes -> Control, or SchemaError naming the field."""
    m = _unpack(data, "ctl", ("cmd", "reason"))
    if m["cmd"] not in CONTROL_COMMANDS:
        raise SchemaError(f"ctl.cmd: unknown command {m['cmd']!r}")
    if not isinstance(m["reason"], str) or len(m["reason"]) > MAX_REASON_CHARS:
        raise SchemaError(f"ctl.reason: expected a string of at most {MAX_REASON_CHARS} characters")
    return Control(cmd=m["cmd"], reason=m["reason"])
