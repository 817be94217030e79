"""The contract between the world process and the robot processes.

Everything two processes agree on lives here and nothing else: message types and their wire encoding
(`messages`; `rx_batch`, the world's array form of a tick's Rx and the same bytes written from it), key
expressions (`keys`) and what a robot knows of its own body (`platform`, sent in every Rx). Nothing here
imports zenoh; only `rx_batch` imports numpy, and only the world imports `rx_batch`.
"""

from swarmsplit.bus_schema._build import refuse_stale

refuse_stale(__path__[0], ("messages",))  # compiled by mypyc (setup.py): never older than its source

from swarmsplit.bus_schema.keys import Keys  # noqa: E402
from swarmsplit.bus_schema.messages import (  # noqa: E402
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
from swarmsplit.bus_schema.platform import Platform  # noqa: E402

__all__ = [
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
