"""bus_schema: round trips, and rejection of everything that is not a valid message."""

from __future__ import annotations

import dataclasses
import math
import struct

import msgpack
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarmsplit.bus_schema.keys import Keys
from swarmsplit.bus_schema.messages import (
    MAX_PACKETS,
    SCHEMA_VERSION,
    Control,
    Packet,
    Payload,
    Rx,
    SchemaError,
    Tx,
    decode_control,
    decode_rx,
    decode_tx,
    encode,
)
from swarmsplit.bus_schema.platform import Platform

PAYLOAD = Payload(c=1.5, w=-0.7, a=(0.6, 0.8), bearings=((2, 0.3), (7, -2.9)), partner=7)
RX = Rx(
    robot_id=3,
    tick=42,
    t=2.688,
    dt=0.064,
    platform=Platform(0.0185, 0.0375, 0.0205),
    odometry=(0.0019, -0.01),
    packets=(Packet(sender=2, range_m=0.12, bearing=1.1, tick=42, payload=PAYLOAD),),
    stimulus=(3.2, -1.0),
)
TX = Tx(robot_id=3, tick=42, wheel_left_rpm=12.5, wheel_right_rpm=-3.0, payload=PAYLOAD)


def wire(msg) -> dict:
    return msgpack.unpackb(encode(msg), raw=False)


def pack(obj) -> bytes:
    return msgpack.packb(obj, use_bin_type=True)


def test_rx_tx_and_control_survive_a_round_trip_exactly():
    # an Rx's payloads keep only the receiver's bearing (the one its controller reads), and that one exactly
    assert decode_rx(encode(RX)).packets[0].payload.bearings == ()
    heard = PAYLOAD._replace(bearings=((3, 0.3), (7, -2.9), (3, 1.0)))
    mine = dataclasses.replace(RX, packets=(RX.packets[0]._replace(payload=heard),))
    back = decode_rx(encode(mine))
    assert back.packets[0].payload == heard._replace(bearings=((3, 0.3),))  # the first, as bearing_of reads
    assert back.packets[0].payload.bearing_of(3) == heard.bearing_of(3) == 0.3
    assert dataclasses.replace(back, packets=mine.packets) == mine
    assert decode_tx(encode(TX)) == TX
    assert decode_control(encode(Control("end", "done"))) == Control("end", "done")
    assert (
        decode_rx(encode(Rx(robot_id=0, tick=0, t=0.0, dt=0.064, platform=RX.platform, odometry=(0.0, 0.0)))).stimulus
        is None
    )


def test_every_message_carries_the_schema_version():
    assert wire(RX)["v"] == wire(TX)["v"] == SCHEMA_VERSION


@pytest.mark.parametrize(
    "mutate, field",
    [
        (lambda m: m.pop("tick"), "rx.tick: missing"),
        (lambda m: m.update(tick="7"), "rx.tick"),
        (lambda m: m.update(tick=True), "rx.tick"),
        (lambda m: m.update(tick=-1), "rx.tick"),
        (lambda m: m.update(t=math.nan), "rx.t"),
        (lambda m: m.pop("dt"), "rx.dt: missing"),
        (lambda m: m.update(dt=0.0), "rx.dt"),
        (lambda m: m.update(dt=math.inf), "rx.dt"),
        (lambda m: m.update(odo=[math.inf, 0.0]), "rx.odo[0]"),
        (lambda m: m.update(odo=[1.0]), "rx.odo"),
        (lambda m: m.update(stim=[1.0, "x"]), "rx.stim[1]"),
        (lambda m: m.update(v=99), "rx.v"),
        (lambda m: m.update(k="tx"), "rx.k"),
        (lambda m: m.update(extra=1), "unknown field"),
        (lambda m: m["pk"][0].__setitem__(1, math.nan), "rx.pk[0].range"),
        (lambda m: m["pk"][0].__setitem__(4, -1), "rx.pk[0].age"),
        (lambda m: m["pk"][0].__setitem__(4, 70_000), "rx.pk[0].age"),
        (lambda m: m["pk"][0][5].update(c=-1.0), "rx.pk[0].payload.c"),
        (lambda m: m["pk"][0][5].update(a=[0.0, math.inf]), "rx.pk[0].payload.a[1]"),
        (lambda m: m["pk"][0][5].update(b=m["pk"][0][5]["b"] + b"\x00"), "rx.pk[0].payload.b: 25 bytes"),
        (lambda m: m["pk"][0][5].update(b=[[2, 0.3]]), "rx.pk[0].payload.b: expected bytes"),
        # the receiver (robot 3) reads its own record: that one is checked (decode_rx, own_bearings)
        (lambda m: m["pk"][0][5].update(b=struct.pack("<IdId", 2, 0.3, 3, math.nan)), "payload.b: record 1"),
        (lambda m: m["pk"][0][5].update(b=struct.pack("<Id", 3, -math.inf)), "payload.b: record 0"),
        (lambda m: m["pk"][0][5].update(b=struct.pack("<Id", 3, 13.0)), "payload.b: record 0"),
        (lambda m: m.update(pk=[m["pk"][0]] * (MAX_PACKETS + 1)), "rx.pk"),
    ],
)
def test_rx_decoder_rejects_bad_fields_naming_them(mutate, field):
    m = wire(RX)
    mutate(m)
    with pytest.raises(SchemaError, match=field.replace("[", r"\[").replace("]", r"\]")):
        decode_rx(pack(m))


def test_an_rx_keeps_and_checks_the_bearing_its_robot_reads_and_no_other():
    m = wire(RX)  # robot 3's Rx; its neighbour heard robots 2**31 (no robot), 7 (NaN) and 3 at 0.5 rad
    m["pk"][0][5]["b"] = struct.pack("<IdIdIdId", 2**31, 0.0, 7, math.nan, 3, 0.5, 3, 0.9)
    assert decode_rx(pack(m)).packets[0].payload.bearings == ((3, 0.5),)  # the first of its own, as bearing_of
    m["pk"][0][5]["b"] = struct.pack("<Id", 0x03000000, 0.0)  # 3's bytes inside another record: not a record of 3
    assert decode_rx(pack(m)).packets[0].payload.bearings == ()
    # every record of a Tx is checked: the world forwards them all, so none that it would forward is bad
    t = wire(TX)
    t["p"]["b"] = struct.pack("<IdId", 2, 0.3, 7, math.nan)
    with pytest.raises(SchemaError, match=r"tx\.p\.b: record 1"):
        decode_tx(pack(t))


@pytest.mark.parametrize(
    "mutate, field",
    [
        (lambda m: m.update(wl=math.nan), "tx.wl"),
        (lambda m: m.update(wr=None), "tx.wr"),
        (lambda m: m.update(id=-3), "tx.id"),
        (lambda m: m.pop("p"), "tx.p: missing"),
        (lambda m: m["p"].update(l="me"), "tx.p.l"),
        (lambda m: m["p"].update(b=struct.pack("<Id", 1, 0.0) * 5000), "tx.p.b: 5000 records"),
    ],
)
def test_tx_decoder_rejects_bad_fields_naming_them(mutate, field):
    m = wire(TX)
    mutate(m)
    with pytest.raises(SchemaError, match=field):
        decode_tx(pack(m))


@pytest.mark.parametrize("data", [b"", b"\xc1", b"\x93\x01\x02", pack([1, 2]), pack({"v": 1}), b"x" * (2 << 20)])
def test_garbage_is_rejected_with_a_schema_error(data):
    for decode in (decode_rx, decode_tx, decode_control):
        with pytest.raises(SchemaError):
            decode(data)


def test_control_rejects_unknown_commands():
    with pytest.raises(SchemaError, match=r"ctl\.cmd"):
        decode_control(pack({"v": SCHEMA_VERSION, "k": "ctl", "cmd": "self-destruct", "reason": ""}))


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=512))
def test_random_bytes_never_raise_anything_but_schema_error(data):
    for decode in (decode_rx, decode_tx, decode_control):
        try:
            decode(data)
        except SchemaError:
            pass


json_like = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**63), 2**63 - 1) | st.floats() | st.text(max_size=8),
    lambda children: st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=4), children, max_size=4),
    max_leaves=30,
)


@settings(max_examples=300, deadline=None)
@given(
    st.dictionaries(
        st.sampled_from(["v", "k", "id", "tick", "t", "dt", "odo", "pk", "stim", "wl", "wr", "p"]), json_like
    )
)
def test_structured_nonsense_never_raises_anything_but_schema_error(obj):
    obj.setdefault("v", SCHEMA_VERSION)
    data = pack(obj)
    for decode in (decode_rx, decode_tx):
        try:
            decode(data)
        except SchemaError:
            pass


def test_keys_name_one_robot_and_parse_back():
    k = Keys("abc123")
    assert k.rx(4) == "swarmsplit/abc123/robot/4/rx"
    assert k.tx(4) == "swarmsplit/abc123/robot/4/tx"
    assert k.robot_id_of(k.tx(4)) == 4
    assert k.robot_id_of(k.alive_robot(9)) == 9
    assert k.robot_id_of("swarmsplit/other/robot/4/tx") is None
    assert k.robot_id_of("swarmsplit/abc123/robot/x/tx") is None
    with pytest.raises(ValueError):
        Keys("bad/run")


def test_rx_bytes_are_msgpack_of_the_rx_map_and_every_encoder_writes_the_same_bytes():
    from swarmsplit.bus_schema.messages import encode_all

    def canonical(rx: Rx) -> bytes:
        packets = [
            [
                p.sender,
                p.range_m,
                p.bearing,
                p.tick,
                p.age,
                {
                    "c": p.payload.c,
                    "w": p.payload.w,
                    "a": list(p.payload.a),
                    "b": b"".join(struct.pack("<Id", i, b) for i, b in p.payload.bearings),
                    "l": p.payload.partner,
                },
            ]
            for p in rx.packets
        ]
        stim = None if rx.stimulus is None else list(rx.stimulus)
        return pack(
            {
                "v": SCHEMA_VERSION,
                "k": "rx",
                "id": rx.robot_id,
                "tick": rx.tick,
                "t": rx.t,
                "dt": rx.dt,
                "pf": list(rx.platform),
                "odo": list(rx.odometry),
                "pk": packets,
                "stim": stim,
                "vw": rx.view,
            }
        )

    def read(b: bytes) -> object:
        return msgpack.unpackb(b, raw=False)

    other = Rx(
        robot_id=4, tick=42, t=2.688, dt=0.064, platform=RX.platform, odometry=(0.0, 0.0), packets=RX.packets * 20
    )  # 16+ packets
    # the same map as msgpack's own packing (which writes small ints shorter than the fixed-width packet heads)
    assert read(encode(RX)) == read(canonical(RX)) and read(encode(other)) == read(canonical(other))
    # sender 2, tick 42 and age 0 as uint32, uint64 and uint16, not fixints
    assert len(encode(RX)) == len(canonical(RX)) + 4 + 8 + 2
    assert encode_all({3: RX, 4: other}) == {3: encode(RX), 4: encode(other)}


@pytest.mark.parametrize("channel", [{}, {"channel.latency_ms": 100.0, "channel.jitter_ms": 80.0, "channel.loss": 0.2}])
def test_the_worlds_array_encoder_writes_the_bytes_of_its_messages(channel):
    from swarmsplit.bus_schema.messages import encode_all
    from swarmsplit.world.scenario import load_scenario
    from swarmsplit.world.sim import World

    world = World(
        load_scenario(
            None,
            {
                "run.robots": 12,
                "run.duration_s": 3.0,
                "lockstep.watchdog_ticks": 100,
                "stimulus.t_on": 1.0,
                "stimulus.t_off": 2.0,
                **channel,
            },
        )
    )
    several_ticks = 0
    while not world.done:
        batch = world.sense_batch()
        rx = batch.messages()
        several_ticks += len(batch.payloads) > 1  # delayed packets from several ticks in one Rx batch
        assert batch.encode() == encode_all(rx)
        assert all(decode_rx(b) == rx[rid] for rid, b in batch.encode().items())
        # every robot broadcasts something new each tick, so each packet must carry its own tick's payload
        replies = {
            r: Tx(
                robot_id=r,
                tick=world.tick,
                wheel_left_rpm=10.0,
                wheel_right_rpm=12.0,
                payload=Payload(c=world.tick + r / 100),
            )
            for r in range(world.n)
        }
        for m in rx.values():
            assert all(p.payload.c == (p.tick - 1 + p.sender / 100 if p.tick else 0.0) for p in m.packets)
        world.step(replies)
    assert several_ticks > 0 or not channel


@pytest.mark.parametrize("depth", [100, 100_000])
def test_deeply_nested_input_is_rejected_not_crashing(depth):
    data = b"\x91" * depth + b"\xc0"  # [[[...[nil]...]]]
    for decode in (decode_rx, decode_tx, decode_control):
        with pytest.raises(SchemaError):
            decode(data)


def test_a_huge_declared_array_is_rejected_before_it_is_built():
    data = b"\xdd\xff\xff\xff\xff"  # array32 claiming 4 billion items, with none following
    with pytest.raises(SchemaError):
        decode_rx(data)


def test_a_reply_for_another_tick_or_from_a_spoofed_sender_is_not_accepted():
    from swarmsplit.world.links import LATE, LinkStats, TxCodec

    stats, accept = LinkStats(), TxCodec().accept
    assert accept(encode(TX), 3, 42, stats) == TX
    assert accept(encode(TX), 3, 43, stats) is LATE and stats.late == 1  # another tick: a valid reply, late
    assert accept(encode(TX), 5, 42, stats) is None and stats.rejected == 1  # robot 3 speaking on 5's key
    assert accept(b"\x00", 3, 42, stats) is None and stats.rejected == 2


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=600))
def test_any_bearing_block_decodes_to_finite_bounded_records_or_is_rejected(block):
    m = wire(TX)
    m["p"]["b"] = block
    try:
        tx = decode_tx(pack(m))
    except SchemaError:
        return
    assert len(block) % 12 == 0
    assert all(0 <= rid <= 1_000_000 and math.isfinite(b) and abs(b) <= 4 * math.pi for rid, b in tx.payload.bearings)


def test_a_nan_bearing_is_found_wherever_it_hides():
    m = wire(TX)
    for k in range(4):
        values = [0.1, -0.2, 0.3, 0.4]
        values[k] = math.nan
        m["p"]["b"] = struct.pack("<" + "Id" * 4, *[x for i, v in enumerate(values) for x in (i, v)])
        with pytest.raises(SchemaError, match=f"tx.p.b: record {k}"):
            decode_tx(pack(m))


def test_bearings_of_other_numeric_types_are_coerced_to_the_same_bytes():
    # the C packing path takes ints and floats as they are; anything else (numpy scalars, a float id, an int
    # bearing) must give the bytes of the coerced values, as the encoder always did
    import numpy as np

    plain = Payload(bearings=((2, 0.3), (7, 1.0)))
    for odd in (((np.int64(2), np.float64(0.3)), (7, 1)), ((2.0, 0.3), (7, np.float32(1.0))), ((True, 0.3),)):
        expected = Payload(bearings=tuple((int(i), float(b)) for i, b in odd))
        assert encode(Tx(0, 0, 0.0, 0.0, Payload(bearings=odd))) == encode(Tx(0, 0, 0.0, 0.0, expected))
    assert decode_tx(encode(Tx(0, 0, 0.0, 0.0, plain))).payload.bearings == ((2, 0.3), (7, 1.0))


@settings(max_examples=300, deadline=None)
@given(
    st.floats(0, 1e8),
    st.floats(-1e3, 1e3),
    st.floats(-1, 1),
    st.floats(-1, 1),
    st.lists(st.tuples(st.integers(0, 1_000_000), st.floats(-3.2, 3.2)), max_size=40),
    st.integers(-1, 1_000_000),
    st.integers(0, 1_000_000),
    st.integers(0, 1 << 40),
    st.floats(-60, 60),
)
def test_a_tx_is_msgpacks_bytes_of_its_map_however_it_is_assembled(c, w, a0, a1, bearings, partner, rid, tick, wl):
    from swarmsplit.bus_schema.messages import _wire, encode_payload

    tx = Tx(rid, tick, wl, -wl, Payload(c=c, w=w, a=(a0, a1), bearings=tuple(bearings), partner=partner))
    assert encode(tx) == pack(_wire(tx))
    assert encode_payload(tx.payload) == pack(_wire(tx)["p"])
