"""The whole pheromone map, for the whole-map merge option (``mobility.merge: whole-map``).

BS-CAP's authors merged whole maps; the paper's Hello carries only the 5 x 5 patch around the
sender. With the option on, every node sends this packet right after each Hello.

Wire layout (version 1), after the common 5-byte header; big-endian::

    off  size         field
      0     2         node_id        u16
      2     4         send_time      u32, milliseconds of the sender's clock
      6     1         nx             u8, cells west to east (1..255)
      7     1         ny             u8, cells south to north (1..255)
      8  ceil(6 nx ny / 8)  codes    6-bit values floor(v * 63), packed MSB first, row-major
                                     from the southernmost row ([iy, ix]); padding bits zero

    body = 8 + ceil(6 nx ny / 8) bytes (2708 bytes for the 60 x 60 map).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from uav_agent.mesh.packet_types import PacketType, WireFormatError, frame, unframe

_NAME = "PheromoneMapShare"
_FIXED = struct.Struct(">HIBB")


def packed_size(n_codes: int) -> int:
    return (6 * n_codes + 7) // 8


def pack_codes(codes: NDArray[np.uint8]) -> bytes:
    """6-bit codes (0..63) packed most significant bit first, zero padded."""
    flat = np.ascontiguousarray(codes, dtype=np.uint8).reshape(-1)
    bits = np.unpackbits(flat[:, None], axis=1)[:, 2:]  # the low 6 bits of each code
    return np.packbits(bits.reshape(-1)).tobytes()


def unpack_codes(data: bytes, n_codes: int) -> NDArray[np.uint8]:
    bits = np.unpackbits(np.frombuffer(data, dtype=np.uint8))
    used = bits[: 6 * n_codes].reshape(n_codes, 6)
    if bits[6 * n_codes :].any():
        raise WireFormatError(f"{_NAME}.codes: padding bits not zero")
    weights = np.array([32, 16, 8, 4, 2, 1], dtype=np.uint8)
    result: NDArray[np.uint8] = (used * weights).sum(axis=1).astype(np.uint8)
    return result


def _header_ms(name: str, codes: NDArray[np.integer], node_id: int, send_time_s: float) -> int:
    """The checks both shares' headers need before encoding; the send time in ms."""
    if codes.ndim != 2:
        raise WireFormatError(f"{name}.codes: shape {codes.shape} not 2-D")
    ny, nx = codes.shape
    if not (1 <= nx <= 255 and 1 <= ny <= 255):
        raise WireFormatError(f"{name}.codes: shape {codes.shape} out of 1..255")
    if not 0 <= node_id <= 0xFFFF:
        raise WireFormatError(f"{name}.node_id: {node_id} out of range 0..65535")
    ms = round(send_time_s * 1000.0)
    if not 0 <= ms <= 0xFFFFFFFF:
        raise WireFormatError(f"{name}.send_time: {send_time_s} s out of range")
    return ms


@dataclass(frozen=True, slots=True, eq=False)
class PheromoneMapShare:
    """A node's whole map as 6-bit codes, ``codes[iy, ix]``."""

    node_id: int
    send_time_s: float
    codes: NDArray[np.uint8]

    def encode(self) -> bytes:
        ms = _header_ms(_NAME, self.codes, self.node_id, self.send_time_s)
        if int(self.codes.max(initial=0)) > 63:
            raise WireFormatError(f"{_NAME}.codes: values must be 0..63")
        ny, nx = self.codes.shape
        body = _FIXED.pack(self.node_id, ms, nx, ny) + pack_codes(self.codes)
        return frame(PacketType.PHEROMONE_MAP, body)

    @classmethod
    def decode(cls, data: bytes | bytearray | memoryview) -> PheromoneMapShare:
        body = bytes(unframe(data, PacketType.PHEROMONE_MAP))
        if len(body) < _FIXED.size:
            raise WireFormatError(f"{_NAME}: body of {len(body)} bytes, need {_FIXED.size}")
        node_id, ms, nx, ny = _FIXED.unpack_from(body, 0)
        if nx == 0 or ny == 0:
            raise WireFormatError(f"{_NAME}.nx: empty map {nx} x {ny}")
        n = nx * ny
        if len(body) != _FIXED.size + packed_size(n):
            raise WireFormatError(
                f"{_NAME}.codes: {len(body) - _FIXED.size} bytes, need {packed_size(n)}"
            )
        codes = unpack_codes(body[_FIXED.size :], n).reshape(ny, nx)
        return cls(node_id, ms / 1000.0, codes)


_WIDE_NAME = "WidePheromoneMapShare"
_WIDE_FIXED = struct.Struct(">HIBBB")
WIDE_BITS = (8, 16)
"""Code widths a wide map share may carry."""


@dataclass(frozen=True, slots=True, eq=False)
class WidePheromoneMapShare:
    """A node's whole map as 8- or 16-bit codes, ``codes[iy, ix]`` (type 11).

    The 6-bit share floors every value to a multiple of 1/63, so a cell visited more than
    about 11 minutes earlier (evaporation 0.6 %/s) reads 0 at every receiver; BS-CAP's
    published code shares full-precision maps. Measured on a point-mass port of that code
    (docs/bscap.md): 6-bit floors cost about 6 points of BS-connected time, 8 bits nothing
    measurable. Added under a new type number, so the wire version is unchanged.

    Wire layout, after the common 5-byte header; big-endian::

        off  size              field
          0     2              node_id     u16
          2     4              send_time   u32, milliseconds of the sender's clock
          6     1              nx          u8, cells west to east (1..255)
          7     1              ny          u8, cells south to north (1..255)
          8     1              bits        u8, 8 or 16
          9  nx ny bits / 8    codes       floor(v * (2^bits - 1)), unsigned big-endian,
                                           row-major from the southernmost row ([iy, ix])

        body = 9 + nx ny bits / 8 bytes (7209 bytes for the 60 x 60 map at 16 bits).
    """

    node_id: int
    send_time_s: float
    bits: int
    codes: NDArray[np.uint16]

    def encode(self) -> bytes:
        if self.bits not in WIDE_BITS:
            raise WireFormatError(f"{_WIDE_NAME}.bits: {self.bits} not in {WIDE_BITS}")
        ms = _header_ms(_WIDE_NAME, self.codes, self.node_id, self.send_time_s)
        top = (1 << self.bits) - 1
        if int(self.codes.max(initial=0)) > top or int(self.codes.min(initial=0)) < 0:
            raise WireFormatError(f"{_WIDE_NAME}.codes: values must be 0..{top}")
        ny, nx = self.codes.shape
        dtype = ">u1" if self.bits == 8 else ">u2"
        body = (
            _WIDE_FIXED.pack(self.node_id, ms, nx, ny, self.bits)
            + np.ascontiguousarray(self.codes, dtype=dtype).tobytes()
        )
        return frame(PacketType.PHEROMONE_MAP_WIDE, body)

    @classmethod
    def decode(cls, data: bytes | bytearray | memoryview) -> WidePheromoneMapShare:
        body = bytes(unframe(data, PacketType.PHEROMONE_MAP_WIDE))
        if len(body) < _WIDE_FIXED.size:
            raise WireFormatError(
                f"{_WIDE_NAME}: body of {len(body)} bytes, need {_WIDE_FIXED.size}"
            )
        node_id, ms, nx, ny, bits = _WIDE_FIXED.unpack_from(body, 0)
        if nx == 0 or ny == 0:
            raise WireFormatError(f"{_WIDE_NAME}.nx: empty map {nx} x {ny}")
        if bits not in WIDE_BITS:
            raise WireFormatError(f"{_WIDE_NAME}.bits: {bits} not in {WIDE_BITS}")
        need = nx * ny * bits // 8
        if len(body) != _WIDE_FIXED.size + need:
            raise WireFormatError(
                f"{_WIDE_NAME}.codes: {len(body) - _WIDE_FIXED.size} bytes, need {need}"
            )
        dtype = ">u1" if bits == 8 else ">u2"
        raw = np.frombuffer(body, dtype=dtype, offset=_WIDE_FIXED.size).reshape(ny, nx)
        return cls(node_id, ms / 1000.0, bits, raw.astype(np.uint16))
