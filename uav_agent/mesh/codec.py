"""Bounds-checked big-endian readers and writers shared by the packet codecs.

Every failure is a :class:`WireFormatError` naming the packet and field, so a decoder built
on :class:`Reader` cannot leak ``struct.error`` or ``IndexError``.
"""

from __future__ import annotations

import math
import operator
import re
import struct
from collections.abc import Sequence

from uav_agent.mesh.packet_types import WireFormatError

_U8 = struct.Struct(">B")
_U16 = struct.Struct(">H")
_U32 = struct.Struct(">I")
_I16 = struct.Struct(">h")
_I32 = struct.Struct(">i")
_FORMAT_ITEM = re.compile(r"(\d*)([a-zA-Z?])")
_UNSIGNED_MAX = {"B": 0xFF, "H": 0xFFFF, "I": 0xFFFFFFFF}


class Reader:
    """Reads fields in order from a body; ``packet`` names the packet in error messages."""

    __slots__ = ("_buf", "_pos", "packet")

    def __init__(self, body: bytes | bytearray | memoryview, packet: str) -> None:
        self._buf = memoryview(body)
        self._pos = 0
        self.packet = packet

    def error(self, field: str, problem: str) -> WireFormatError:
        """An error for ``field`` of this packet (to raise)."""
        return WireFormatError(f"{self.packet}.{field}: {problem}")

    def _take(self, n: int, field: str) -> memoryview:
        end = self._pos + n
        if end > len(self._buf):
            raise self.error(
                field, f"truncated (need {n} bytes at offset {self._pos}, body is {len(self._buf)})"
            )
        chunk = self._buf[self._pos : end]
        self._pos = end
        return chunk

    def u8(self, field: str) -> int:
        return int(_U8.unpack(self._take(1, field))[0])

    def u16(self, field: str) -> int:
        return int(_U16.unpack(self._take(2, field))[0])

    def u32(self, field: str) -> int:
        return int(_U32.unpack(self._take(4, field))[0])

    def i16(self, field: str) -> int:
        return int(_I16.unpack(self._take(2, field))[0])

    def i32(self, field: str) -> int:
        return int(_I32.unpack(self._take(4, field))[0])

    def raw(self, n: int, field: str) -> bytes:
        return bytes(self._take(n, field))

    def unpack(self, layout: struct.Struct, field: str) -> tuple[int, ...]:
        """The fields of ``layout`` (integers only) at once: the bounds-checked equivalent
        of reading them one by one, at one call's cost (Notify link lists, id lists)."""
        return tuple(layout.unpack(self._take(layout.size, field)))

    def remaining(self) -> int:
        """Bytes not read yet."""
        return len(self._buf) - self._pos

    def done(self) -> None:
        """Require the body to be fully consumed."""
        if self._pos != len(self._buf):
            raise self.error("end", f"{len(self._buf) - self._pos} unexpected trailing bytes")


class Writer:
    """Appends range-checked fields; out-of-range values raise :class:`WireFormatError`."""

    __slots__ = ("_parts", "packet")

    def __init__(self, packet: str) -> None:
        self._parts: list[bytes] = []
        self.packet = packet

    def _check(self, value: int, lo: int, hi: int, field: str) -> int:
        try:
            value = operator.index(value)  # accepts numpy ints, rejects floats
        except TypeError:
            raise WireFormatError(f"{self.packet}.{field}: {value!r} is not an integer") from None
        if not lo <= value <= hi:
            raise WireFormatError(f"{self.packet}.{field}: {value} out of range {lo}..{hi}")
        return value

    def u8(self, value: int, field: str) -> None:
        self._parts.append(_U8.pack(self._check(value, 0, 0xFF, field)))

    def u16(self, value: int, field: str) -> None:
        self._parts.append(_U16.pack(self._check(value, 0, 0xFFFF, field)))

    def u32(self, value: int, field: str) -> None:
        self._parts.append(_U32.pack(self._check(value, 0, 0xFFFFFFFF, field)))

    def i16(self, value: int, field: str) -> None:
        self._parts.append(_I16.pack(self._check(value, -0x8000, 0x7FFF, field)))

    def i32(self, value: int, field: str) -> None:
        self._parts.append(_I32.pack(self._check(value, -0x80000000, 0x7FFFFFFF, field)))

    def raw(self, data: bytes) -> None:
        self._parts.append(data)

    def pack(self, layout: struct.Struct, values: Sequence[int], field: str) -> None:
        """``values`` as the unsigned fields of ``layout`` (``B``, ``H``, ``I`` only), checked
        as :meth:`u8`, :meth:`u16` and :meth:`u32` check them, with their errors."""
        try:
            self._parts.append(layout.pack(*values))
        except struct.error:
            # struct refuses exactly what _check refuses: say which value, as the one-by-one
            # writers would.
            codes = _field_codes(layout.format)
            if len(codes) != len(values):
                raise WireFormatError(
                    f"{self.packet}.{field}: {len(values)} values for {len(codes)} fields"
                ) from None
            for code, value in zip(codes, values, strict=True):
                self._check(value, 0, _UNSIGNED_MAX[code], field)
            raise  # not reached: some value above failed its check

    def getvalue(self) -> bytes:
        return b"".join(self._parts)


def _field_codes(fmt: str) -> str:
    """``">2HB"`` -> ``"HHB"``: one code per field of a struct format."""
    return "".join(code * int(count or 1) for count, code in _FORMAT_ITEM.findall(fmt))


def fixed_point(value: float, scale: float, packet: str, field: str) -> int:
    """``round(value * scale)`` as an int; NaN and infinities raise WireFormatError."""
    scaled = value * scale
    if not math.isfinite(scaled):
        raise WireFormatError(f"{packet}.{field}: {value} is not finite")
    return round(scaled)
