"""The contract between the world process and the robot processes.

Everything two processes agree on lives here: message types and their wire encoding
(`messages`), key expressions (`keys`) and the E-puck platform constants (`platform`).
Nothing in this package imports zenoh except `transport`, which the controller never uses.
"""

from bus_schema.keys import Keys
from bus_schema.messages import (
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
from bus_schema.platform import EPUCK, Platform

__all__ = [
    "EPUCK",
    "SCHEMA_VERSION",
    "Control",
    "Keys",
    "Packet",
    "Payload",
    "Platform",
    "Rx",
    "SchemaError",
    "Tx",
    "decode_control",
    "decode_rx",
    "decode_tx",
    "encode",
]
