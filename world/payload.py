"""The board's payload budget (`channel.payload_bytes`): what of a robot's broadcast fits in one IR message.

A real E-puck range-and-bearing board carries a few bytes a message: the ARGoS e-puck plugin takes 1 to 4
(its `data_size`), the DEMIURGE firmware of the board at most 32 bits. The broadcast of bus_schema's Payload
is then packed into that many bits, each field quantised:

    c          8 bits, logarithmic from 0.01 to 1e8 rad/s (0 below), about 9.5 % a step: turn rates and announcements
    a          6 bits, the control vector's angle in the sender's frame (5.6 degrees a step; a is a unit vector)
    partner    ceil(log2(N + 1)) bits: a robot id or none
    bearings   what is left, in entries of (id, bearing): the id as partner, the bearing in 8 bits (1.4 degrees)
    w          not carried (no controller here reads a neighbour's w)

When the sender heard more neighbours than entries fit, it says part of its list each tick, in turn: the
entries it sends start where the last tick's stopped. 0 bytes (the default) is no budget: the payload as
the robot sent it. The receiver gets the fields as quantised, as floats, in the same Payload.
"""

from __future__ import annotations

import math

from swarmsplit.bus_schema.messages import Payload
from swarmsplit.runtime import detmath
from swarmsplit.runtime.typed_toml import ConfigError

C_BITS, A_BITS, BEARING_BITS = 8, 6, 8
C_MIN, C_MAX = 0.01, 1e8
_C_STEP = detmath.log(C_MAX / C_MIN) / ((1 << C_BITS) - 2)  # codes 1 .. 255 span C_MIN .. C_MAX; 0 is zero


def quantise_c(c: float) -> float:
    """c on the board's logarithmic scale (code 0: zero)."""
    if c < C_MIN:
        return 0.0
    code = min(round(detmath.log(c / C_MIN) / _C_STEP), (1 << C_BITS) - 2)
    return C_MIN * detmath.exp(code * _C_STEP)


def quantise_angle(angle: float, bits: int) -> float:
    """An angle on a circle of 2^bits steps, wrapped to (-pi, pi]."""
    steps = 1 << bits
    q = round(angle / (2.0 * math.pi) * steps) % steps
    a = q * 2.0 * math.pi / steps
    return a - 2.0 * math.pi if a > math.pi else a


class PayloadBudget:
    """Packs each robot's broadcast into `payload_bytes` (0: no budget), with each robot's rotation over its
    list of bearings."""

    def __init__(self, robots: int, payload_bytes: int) -> None:
        self.bytes = payload_bytes
        self.id_bits = max(1, robots.bit_length())  # ceil(log2(robots + 1)), in integers
        self.header_bits = C_BITS + A_BITS + self.id_bits
        self.entries = (8 * payload_bytes - self.header_bits) // (self.id_bits + BEARING_BITS)
        if payload_bytes and self.entries < 0:
            raise ConfigError(
                f"channel.payload_bytes: {payload_bytes} bytes cannot hold the header of a broadcast (c {C_BITS} bits, "
                f"a {A_BITS} bits, partner {self.id_bits} bits at {robots} robots: {self.header_bits} bits)"
            )
        self._next = [0] * robots  # where each sender's next turn over its bearings starts

    def pack(self, sender: int, p: Payload) -> Payload:
        if not self.bytes:
            return p
        bearings = p.bearings
        k = self.entries
        if len(bearings) > k:
            start = self._next[sender] % len(bearings)
            bearings = (bearings + bearings)[start : start + k]
            self._next[sender] = start + k
        ax, ay = p.a
        angle = quantise_angle(detmath.atan2(ay, ax), A_BITS) if (ax, ay) != (0.0, 0.0) else 0.0
        return Payload(
            c=quantise_c(p.c),
            w=0.0,
            a=(detmath.cos(angle), detmath.sin(angle)),
            bearings=tuple((rid, quantise_angle(b, BEARING_BITS)) for rid, b in bearings),
            partner=p.partner,
        )
