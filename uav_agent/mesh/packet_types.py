"""Packet types and the common header of every mesh packet.

Every packet starts with the same 5-byte header (all multi-byte fields big-endian)::

     0        1        2        3        4
    +--------+--------+--------+--------+--------+-- ... --+
    | magic  | version|  type  |   body length   |  body   |
    |  0x50  |  0x02  |  u8    |   u16 (bytes)   |         |
    +--------+--------+--------+--------+--------+-- ... --+

* ``magic`` 0x50 ('P') rejects stray datagrams cheaply.
* ``version`` is the wire-format version of the whole protocol (currently 2). A decoder
  accepts only versions it knows; any change to any body layout bumps it.
* ``type`` is a :class:`PacketType`; unknown values are rejected.
* ``body length`` counts the bytes after the header and must match exactly: no trailing
  bytes, no truncation. (A packet never exceeds 65535 + 5 bytes; a data packet of 1.5 kB
  fits with room to spare.)

The header carries no addresses: source and destination of a hop belong to the radio
layer's frame, and each body carries the ids its protocol needs.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from enum import IntEnum

from uav_agent.values import fast_frozen_init

MAGIC = 0x50
WIRE_VERSION = 3
HEADER = struct.Struct(">BBBH")
HEADER_SIZE = HEADER.size  # 5


class WireFormatError(ValueError):
    """Bytes that are not a valid packet (or a value that cannot be encoded).

    The message is one line naming the packet and the field, e.g.
    ``"Hello.patch: padding bits not zero"``. Decoders raise nothing else.
    """


class PacketType(IntEnum):
    """Mesh packet types (wire value of the header's ``type`` byte). 0 is reserved."""

    HELLO = 1
    RREQ = 2
    RREP = 3
    RERR = 4
    NOTIFY_SOURCE = 5
    DATA = 6
    ACK = 7
    PHEROMONE_MAP = 8
    ROUTE_SETUP = 9
    DATA_BURST = 10
    PHEROMONE_MAP_WIDE = 11
    PLANNED_POINTS = 12


@fast_frozen_init
@dataclass(frozen=True, slots=True)
class PacketHeader:
    """The common header.

    Attributes:
        packet_type: what the body is.
        body_length: bytes after the header.
        version: wire-format version (only :data:`WIRE_VERSION` is accepted).
    """

    packet_type: PacketType
    body_length: int
    version: int = WIRE_VERSION

    def encode(self) -> bytes:
        if not 0 <= self.body_length <= 0xFFFF:
            raise WireFormatError(f"Header.body_length: {self.body_length} out of range 0..65535")
        return HEADER.pack(MAGIC, self.version, int(self.packet_type), self.body_length)

    @classmethod
    def decode(cls, data: bytes | bytearray | memoryview) -> PacketHeader:
        """Parse and check the header of a whole packet (including its length)."""
        buf = memoryview(data)
        if len(buf) < HEADER_SIZE:
            raise WireFormatError(f"Header: {len(buf)} bytes, need at least {HEADER_SIZE}")
        magic, version, ptype, length = HEADER.unpack_from(buf, 0)
        if magic != MAGIC:
            raise WireFormatError(f"Header.magic: 0x{magic:02x}, expected 0x{MAGIC:02x}")
        if version != WIRE_VERSION:
            raise WireFormatError(f"Header.version: {version} not supported")
        try:
            packet_type = PacketType(ptype)
        except ValueError:
            raise WireFormatError(f"Header.type: unknown packet type {ptype}") from None
        if length != len(buf) - HEADER_SIZE:
            raise WireFormatError(
                f"Header.body_length: {length} but {len(buf) - HEADER_SIZE} body bytes"
            )
        return cls(packet_type=packet_type, body_length=length, version=version)


def frame(packet_type: PacketType, body: bytes) -> bytes:
    """Header + body."""
    return PacketHeader(packet_type, len(body)).encode() + body


def unframe(data: bytes | bytearray | memoryview, expected: PacketType) -> memoryview:
    """Check the header of a whole packet of type ``expected``; return its body."""
    header = PacketHeader.decode(data)
    if header.packet_type != expected:
        raise WireFormatError(f"{expected.name}: header type is {header.packet_type.name}")
    return memoryview(data)[HEADER_SIZE:]


def peek_type(data: bytes | bytearray | memoryview) -> PacketType:
    """The type of a whole packet, after checking its header (for dispatch)."""
    return PacketHeader.decode(data).packet_type
