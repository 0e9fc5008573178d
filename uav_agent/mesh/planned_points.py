"""The planned-points share (type 12): every next waypoint a node has heard of, with its age.

BS-CAP's gossip BS-connectivity rule (``mobility.connectivity: gossip``) runs the published
candidate test on each UAV's own picture of the graph of next waypoints. That picture is
built from these shares: every node sends one right after each periodic Hello, listing the
next-waypoint cells it knows (its own included) and how old each report is. A receiver keeps
the youngest report per node (:class:`uav_agent.mesh.planned_map.PlannedMap`), so a UAV's
plan spreads one Hello period per hop at most. Added under a new type number, so the wire
version is unchanged; only the gossip rule sends it.

Wire layout, after the common 5-byte header; big-endian::

    off  size  field
      0     2  node_id      u16, the sender
      2     1  count k      u8, entries that follow (0..255)
      3    5k  entries      each: u16 node id, u8 ix, u8 iy (its next-waypoint cell,
                            never (255, 255)), u8 age (0.1 s steps, 0..25.5 s, rounded up)

    body = 3 + 5 k bytes.

Canonical: entries in increasing node id, no id twice, every cell byte 0..254. The sender's
own entry (age 0) is one of them when it has a next waypoint.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from uav_agent.mesh.hello import CELL_NONE
from uav_agent.mesh.packet_types import PacketType, WireFormatError, frame, unframe
from uav_agent.mobility.grid import Cell

__all__ = ["AGE_STEP_S", "MAX_AGE_CODE", "MAX_ENTRIES", "PlannedPoint", "PlannedPointsShare"]

_NAME = "PlannedPointsShare"
_FIXED = struct.Struct(">HB")
_ENTRY = struct.Struct(">HBBB")
AGE_STEP_S = 0.1
"""The age field's unit, seconds."""
MAX_AGE_CODE = 255
"""The largest age code (25.5 s)."""
MAX_ENTRIES = 255
"""The most entries one share holds (the count is a u8)."""


def age_code(age_s: float) -> int:
    """An age in seconds as its wire code: 0.1 s steps, rounded up (a receiver never takes
    a report for younger than it is), at most :data:`MAX_AGE_CODE`."""
    if not age_s >= 0.0:
        raise WireFormatError(f"{_NAME}.age: {age_s} s is negative")
    # The small slack keeps a float age of exactly k steps (0.30000000000000004) at k.
    return min(MAX_AGE_CODE, math.ceil(age_s / AGE_STEP_S - 1e-9))


@dataclass(frozen=True, slots=True)
class PlannedPoint:
    """One node's next-waypoint cell as the sender knows it, and how old that report is."""

    node_id: int
    cell: Cell
    age_code: int

    @property
    def age_s(self) -> float:
        return self.age_code * AGE_STEP_S


@dataclass(frozen=True, slots=True)
class PlannedPointsShare:
    """A node's known next waypoints (type 12), entries in increasing node id."""

    node_id: int
    entries: tuple[PlannedPoint, ...]

    def encode(self) -> bytes:
        if not 0 <= self.node_id <= 0xFFFF:
            raise WireFormatError(f"{_NAME}.node_id: {self.node_id} out of range 0..65535")
        if len(self.entries) > MAX_ENTRIES:
            raise WireFormatError(f"{_NAME}.count: {len(self.entries)} entries, at most 255")
        parts = [_FIXED.pack(self.node_id, len(self.entries))]
        previous = -1
        for e in self.entries:
            _check_entry(e.node_id, e.cell, e.age_code, previous)
            previous = e.node_id
            parts.append(_ENTRY.pack(e.node_id, e.cell[0], e.cell[1], e.age_code))
        return frame(PacketType.PLANNED_POINTS, b"".join(parts))

    @classmethod
    def decode(cls, data: bytes | bytearray | memoryview) -> PlannedPointsShare:
        body = bytes(unframe(data, PacketType.PLANNED_POINTS))
        if len(body) < _FIXED.size:
            raise WireFormatError(f"{_NAME}: body of {len(body)} bytes, need {_FIXED.size}")
        node_id, count = _FIXED.unpack_from(body, 0)
        need = _FIXED.size + _ENTRY.size * count
        if len(body) != need:
            raise WireFormatError(
                f"{_NAME}.count: {count} entries need {need} bytes, got {len(body)}"
            )
        entries = []
        previous = -1
        for off in range(_FIXED.size, need, _ENTRY.size):
            node, ix, iy, age = _ENTRY.unpack_from(body, off)
            _check_entry(node, (ix, iy), age, previous)
            previous = node
            entries.append(PlannedPoint(node, (ix, iy), age))
        return cls(node_id, tuple(entries))


def _check_entry(node_id: int, cell: Cell, age: int, previous: int) -> None:
    if not 0 <= node_id <= 0xFFFF:
        raise WireFormatError(f"{_NAME}.entry.node_id: {node_id} out of range 0..65535")
    if node_id <= previous:
        raise WireFormatError(
            f"{_NAME}.entry.node_id: {node_id} after {previous}, not in increasing order"
        )
    ix, iy = cell
    if not (0 <= ix < CELL_NONE and 0 <= iy < CELL_NONE):
        raise WireFormatError(f"{_NAME}.entry.cell: {cell} out of range 0..254")
    if not 0 <= age <= MAX_AGE_CODE:
        raise WireFormatError(f"{_NAME}.entry.age: {age} out of range 0..255")
