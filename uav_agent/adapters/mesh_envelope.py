"""The envelope every emulated radio frame travels in between agent processes.

Agent processes emulate the radio over Zenoh (``zenoh_mesh.py``): each mesh packet (the
opaque bytes of a :class:`uav_agent.core.io.Frame`) is wrapped in this envelope, which says
who sent it, to whom, from where and when, and a tag that proves it came from a holder of
the run key (``docs/security.md``). The receiver's range gate reads the sender's position
from it. The layout (version 2: big-endian, 29-byte header, the payload, a 16-byte tag) is
documented with pinned vectors in ``docs/mesh.md``:

======  ====  ==============  ====================================================
Offset  Size  Field           Encoding
======  ====  ==============  ====================================================
0       2     magic           ``5A 4D`` (``"ZM"``)
2       1     version         2 (1 had no tag and is refused)
3       2     sender          u16 node id, 0..0xFFFE
5       2     dest            u16 node id, ``0xFFFF`` = broadcast
7       4     east            i32, sender position east, centimetres
11      4     north           i32, sender position north, centimetres
15      8     send time       u64, run clock, microseconds
23      4     seq             u32, the sender's frame counter (the replay counter)
27      2     payload length  u16, the payload's bytes (the tag follows them)
29      n     payload         the mesh packet, opaque here
29+n    16    tag             HMAC-SHA256 under the run's MAC key over bytes 0..29+n,
                              truncated to 16 bytes
======  ====  ==============  ====================================================

The tag covers the sender's id and its frame counter (both in the header), so a receiver's
replay window per sender (:class:`uav_agent.security.ReplayWindow`) refuses a copy.
Decoding bad bytes raises :class:`EnvelopeError` (a ``ValueError``) with a one-line message
naming the field, and nothing else; :func:`decode` checks the layout only and
:func:`authentic` the tag. Encoding a value that does not fit its field raises the same
error. A byte string that decodes re-encodes (with the same key) to exactly the same bytes.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from uav_agent.mobility.grid import Vec2
from uav_agent.security.mac import TAG_SIZE, Mac

MAGIC = b"ZM"
VERSION = 2
BROADCAST = 0xFFFF
"""The dest id of a broadcast on the wire (``Envelope.dest`` is None then)."""

_HEADER = struct.Struct(">2sBHHiiQIH")
HEADER_SIZE = _HEADER.size
"""Bytes before the payload (29)."""
MIN_SIZE = HEADER_SIZE + TAG_SIZE
"""The shortest envelope: no payload (45 bytes)."""
MAX_PAYLOAD = 0xFFFF

_I32_MIN = -(2**31)
_I32_MAX = 2**31 - 1
_U16_MAX = 0xFFFF
_U32_MAX = 2**32 - 1
_U64_MAX = 2**64 - 1


class EnvelopeError(ValueError):
    """Bytes that are not a valid envelope, or a value that does not fit its field."""


def _error(field: str, problem: str) -> EnvelopeError:
    return EnvelopeError(f"Envelope.{field}: {problem}")


def _check_range(field: str, value: int, low: int, high: int) -> None:
    if not low <= value <= high:
        raise _error(field, f"{value} outside {low}..{high}")


def _fixed(field: str, value: float, scale: float, low: int, high: int) -> int:
    if not math.isfinite(value):
        raise _error(field, f"{value} is not finite")
    steps = round(value * scale)
    _check_range(field, steps, low, high)
    return steps


@dataclass(frozen=True, slots=True)
class Envelope:
    """One emulated radio frame: the wire fields as integers, plus the opaque payload.

    ``dest`` None is a broadcast. Use :meth:`make` to build one from metres and seconds.
    """

    sender: int
    dest: int | None
    east_cm: int
    north_cm: int
    send_time_us: int
    seq: int
    payload: bytes

    @classmethod
    def make(
        cls,
        sender: int,
        dest: int | None,
        position: Vec2,
        send_time_s: float,
        seq: int,
        payload: bytes,
    ) -> Envelope:
        """An envelope from SI values, rounded to the wire's steps (1 cm, 1 µs)."""
        return cls(
            sender=sender,
            dest=dest,
            east_cm=_fixed("east", position[0], 100.0, _I32_MIN, _I32_MAX),
            north_cm=_fixed("north", position[1], 100.0, _I32_MIN, _I32_MAX),
            send_time_us=_fixed("send_time", send_time_s, 1e6, 0, _U64_MAX),
            seq=seq,
            payload=payload,
        )

    @property
    def position(self) -> Vec2:
        """The sender's position, east/north metres."""
        return (self.east_cm / 100.0, self.north_cm / 100.0)

    @property
    def send_time_s(self) -> float:
        return self.send_time_us / 1e6

    def encode(self, mac: Mac) -> bytes:
        """The envelope's bytes, tagged under ``mac``; :class:`EnvelopeError` if a field
        does not fit."""
        _check_range("sender", self.sender, 0, BROADCAST - 1)
        if self.dest is not None:
            _check_range("dest", self.dest, 0, BROADCAST - 1)
        _check_range("east", self.east_cm, _I32_MIN, _I32_MAX)
        _check_range("north", self.north_cm, _I32_MIN, _I32_MAX)
        _check_range("send_time", self.send_time_us, 0, _U64_MAX)
        _check_range("seq", self.seq, 0, _U32_MAX)
        _check_range("length", len(self.payload), 0, MAX_PAYLOAD)
        header = _HEADER.pack(
            MAGIC,
            VERSION,
            self.sender,
            BROADCAST if self.dest is None else self.dest,
            self.east_cm,
            self.north_cm,
            self.send_time_us,
            self.seq,
            len(self.payload),
        )
        body = header + bytes(self.payload)
        return body + mac.tag(body)


def authentic(data: bytes, mac: Mac) -> bool:
    """Whether the tag at the end of ``data`` is ``mac``'s over everything before it."""
    return len(data) >= MIN_SIZE and mac.verify(data[-TAG_SIZE:], data[:-TAG_SIZE])


def decode(data: bytes | bytearray | memoryview) -> Envelope:
    """The envelope in ``data``; :class:`EnvelopeError` naming the field if it is not one.

    The layout only: whether the tag is right is :func:`authentic`'s to say.
    """
    buf = bytes(data)
    if len(buf) < MIN_SIZE:
        field = "magic" if len(buf) < 2 else "header"
        raise _error(
            field, f"truncated ({len(buf)} bytes, header and tag are {HEADER_SIZE} + {TAG_SIZE})"
        )
    magic, version, sender, dest, east, north, send_us, seq, length = _HEADER.unpack_from(buf)
    if magic != MAGIC:
        raise _error("magic", f"expected {MAGIC.hex()}, got {magic.hex()}")
    if version != VERSION:
        raise _error("version", f"{version} not supported (this is version {VERSION})")
    if sender == BROADCAST:
        raise _error("sender", "0xFFFF is the broadcast id, not a sender")
    body = len(buf) - MIN_SIZE
    if length != body:
        raise _error("length", f"says {length} payload bytes, {body} follow before the tag")
    return Envelope(
        sender=int(sender),
        dest=None if dest == BROADCAST else int(dest),
        east_cm=int(east),
        north_cm=int(north),
        send_time_us=int(send_us),
        seq=int(seq),
        payload=buf[HEADER_SIZE:-TAG_SIZE],
    )
