"""The Hello message: what every UAV and the BS broadcasts every Hello period.

Wire layout (defined in version 2, sent with version byte 3 since the RREQ changed), after
the common 5-byte header (see :mod:`uav_agent.mesh.packet_types`); offsets are into the body,
all fields big-endian::

    off size field                 encoding
      0    2 node_id               u16
      2    4 send_time             u32, milliseconds of the sender's clock
      6    4 position east         i32, centimetres
     10    4 position north        i32, centimetres
     14    2 velocity east         i16, cm/s
     16    2 velocity north        i16, cm/s
     18    2 next-waypoint cell    u8 ix, u8 iy; (255, 255) = none
     20    2 patch centre cell     u8 ix, u8 iy (the sender's cell)
     22   19 pheromone patch       25 x 6-bit codes, packed MSB first, 2 zero pad bits
     41    1 hop count to BS       u8, 255 = no route
     42    2 residual energy En    u16, 0.01 % (0..10000)
     44    1 IL                    u8, interfering active links
     45    1 flags                 bit 0 mask announced, bit 1 mask orientation
                                   (0 east-west, 1 north-south), bit 2 target UAV
                                   (monitoring the target in the next-waypoint
                                   cell), bits 3-7 zero
     46    2 mask centre cell      u8 ix, u8 iy; (255, 255) iff no mask
     48    4 BS sequence number    u32, freshest BS Hello number known; 0 = none
     52    1 planned hop count     u8, 255 = none (version 2; see below)
     53    2 planned parent        u16 node id, 0xffff = none
     55    4 planned BS sequence   u32, the BS number the planned hop count rests on
     59    2 loiter radius         u16, decimetres; 0 = not loitering (version 2)
     61    4 loiter centre east    i32, centimetres; 0 unless loitering
     65    4 loiter centre north   i32, centimetres; 0 unless loitering
     69    1 planned count m       u8 (version 2)
     70    1 neighbour count n     u8
     71   8n neighbour entries     each: u16 id, u16 LLT (0.1 s), u16 En (0.01 %),
                                   u8 IL, u8 flags (bit 0 link active, bits 1-7 zero)
 71+8n   6m planned neighbours   each: u16 id, u8 ix, u8 iy (its next-waypoint cell),
                                   u16 its planned parent (version 2)

    body = 71 + 8 n + 6 m bytes; packet = 76 + 8 n + 6 m bytes.

Version 2 added the planned route and the loiter circle. The *planned hop count* is the
hop count to the BS over the graph of announced next waypoints (BS = 0; see
:mod:`uav_agent.mesh.planned_route`): the distributed BS-connectivity rule of BS-CAP reads
it. Its *parent* is the neighbour it rests on (none for the BS and without a planned
route), so that a receiver does not count a route that runs back through itself; the
*planned BS sequence* dates it as ``bs_seq`` dates the hop count. The planned fields are
canonical: no planned route = (255, 0xffff, 0); the BS = (0, 0xffff, its number); any
other planned route names a parent. A loitering node (a target UAV, a relay) announces the
circle it flies, so that link lifetimes to it are predicted along the circle. The
*planned neighbours* are the UAVs whose planned route counts for the sender, with their
next-waypoint cells and planned parents: two hops of the planned graph, so that a receiver
can tell a candidate waypoint near a node it does not hear itself is still BS-connected.

The BS numbers its Hellos 1, 2, 3, ...; every other node announces the highest number it
has heard (DSDV-style destination sequence numbers, which let a receiver tell a live route
to the BS from a stale one; see :mod:`uav_agent.mesh.neighbours`).

The patch holds the 5 x 5 cells around the patch centre in row-major order, southernmost
row first, west to east within a row (the ``[iy, ix]`` convention): code ``k`` at index
``5 (dy + 2) + (dx + 2)``. Cells are ``(ix, iy)`` grid indices, 0..254 each.

Encoding is canonical: every byte string that decodes re-encodes to itself (reserved bits
and unused fields must be zero or the "none" value). Decoding bad bytes raises only
:class:`~uav_agent.mesh.packet_types.WireFormatError`.

Speed: the engine encodes and decodes Hellos by the hundred thousand, so ``encode`` and
``decode`` first try the whole packet in one ``struct`` call checked by plain comparisons;
on any doubt they hand over to the field-by-field codec (``_encode_checked`` /
``_decode_checked``), which is the reference and words every error. The tests hold the two
paths to the same bytes, values and messages.
"""

from __future__ import annotations

import math
import operator
import struct
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from uav_agent.mesh.codec import Reader, Writer, fixed_point
from uav_agent.mesh.packet_types import (
    HEADER_SIZE,
    MAGIC,
    WIRE_VERSION,
    PacketType,
    WireFormatError,
    frame,
    unframe,
)
from uav_agent.mobility.grid import Cell, Vec2
from uav_agent.mobility.mask import MaskOrientation
from uav_agent.values import fast_frozen_init

HOP_INFINITE = 255
"""Wire value of "no route to the BS"."""
CELL_NONE = 255
"""Wire value of both cell bytes when there is no cell."""
PATCH_CELLS = 25
PATCH_BYTES = 19  # ceil(25 * 6 / 8)
FIXED_BODY_SIZE = 71
PLANNED_ENTRY_SIZE = 6
PARENT_NONE = 0xFFFF
"""Wire value of "no planned parent"."""
NEIGHBOUR_ENTRY_SIZE = 8

_FLAG_MASK = 0x01
_FLAG_MASK_NORTH_SOUTH = 0x02
_FLAG_TARGET = 0x04
_FLAG_LINK_ACTIVE = 0x01
_NAME = "Hello"

# Fast paths (see the module docstring): the fast path returns only what the checked path
# would, and returns None (or raises, for encode) whenever it has any doubt.
_FIXED_FORMAT = ">BBBH" + "HIiihhBBBB19sBHBBBBI" + "BHIHiiBB"  # header, body offsets 0..70
_ENTRY_FORMAT = "HHHBB"
_FIXED_PACKET = struct.Struct(_FIXED_FORMAT)
_PLANNED_FORMAT = "HBBH"
_ENTRY = struct.Struct(">" + _ENTRY_FORMAT)
_PLANNED = struct.Struct(">" + _PLANNED_FORMAT)
_PACKETS: dict[tuple[int, int], struct.Struct] = {}  # whole-packet layout by entry counts
_HELLO_TYPE = int(PacketType.HELLO)
_FLAGS_KNOWN = _FLAG_MASK | _FLAG_MASK_NORTH_SOUTH | _FLAG_TARGET
_isfinite = math.isfinite
_PLAIN_NUMBERS = frozenset((float, int))
_UINT8 = np.dtype(np.uint8)


def _swar_steps() -> tuple[tuple[tuple[int, int, int], ...], tuple[tuple[int, int, int], ...]]:
    """Bit operations on one Python int that pack 6-bit codes held one per byte back to
    back (MSB first, as the patch field wants them), and the ones that undo that.

    Packing step ``s`` (1..5) works on lanes of ``2**(s + 3)`` bits: two halves of
    ``h = 2**(s + 2)`` bits, each holding ``f = 3 * 2**s`` bits of codes at its bottom. Every
    high half moves right by ``h - f = 2**s``, against its low half, so that the lane holds
    ``2 f`` bits of codes at its bottom (the next step's ``f``). Unpacking runs the
    steps backwards, moving the top ``f`` of a lane's ``2 f`` bits up by the same shift.
    Each step is ``(shift, high mask, low mask)``; the masks span 256 bits (32 code bytes).
    """
    pack, unpack = [], []
    for s in range(1, 6):
        lane, half, f = 2 ** (s + 3), 2 ** (s + 2), 3 * 2**s
        lanes = range(256 // lane)
        halves = sum(((1 << half) - 1) << (k * lane) for k in lanes)
        low_f = sum(((1 << f) - 1) << (k * lane) for k in lanes)
        pack.append((half - f, halves << half, halves))
        unpack.append((half - f, low_f << f, low_f))
    return tuple(pack), tuple(unpack[::-1])


_PACK_STEPS, _UNPACK_STEPS = _swar_steps()
_CODE_HIGH_BITS = int.from_bytes(b"\xc0" * PATCH_CELLS, "big")  # set in a byte iff code > 63


@fast_frozen_init
@dataclass(frozen=True, slots=True)
class MaskAnnouncement:
    """A TC-Pipe pheromone mask announced by a node on an active route."""

    centre_cell: Cell
    orientation: MaskOrientation


@fast_frozen_init
@dataclass(frozen=True, slots=True)
class NeighbourEntry:
    """One entry of the per-neighbour list (sent by nodes next to an active route).

    Attributes:
        node_id: the neighbour.
        llt_s: predicted lifetime of the link to it, seconds (0..6553.5; cap before).
        energy_pct: its residual energy, percent.
        il: its interfering-link count.
        link_active: whether the link carried data in the last Hello period.
    """

    node_id: int
    llt_s: float
    energy_pct: float
    il: int
    link_active: bool


@fast_frozen_init
@dataclass(frozen=True, slots=True)
class PlannedEntry:
    """A planned neighbour of the sender: a UAV whose planned route counts for it.

    Attributes:
        node_id: that UAV.
        cell: its announced next-waypoint cell.
        parent: its planned parent (whom its planned route rests on).
    """

    node_id: int
    cell: Cell
    parent: int


@fast_frozen_init
@dataclass(frozen=True, slots=True)
class Hello:
    """A Hello. Values are SI; encoding quantises them (see the module docstring).

    Attributes:
        node_id: sender id.
        send_time_s: sender's time of sending, seconds (quantised to 1 ms).
        position: sender's ``(e, n)``, metres (quantised to 1 cm).
        velocity: sender's ``(ve, vn)``, m/s (quantised to 1 cm/s).
        patch_centre_cell: the cell the patch is centred on (the sender's cell).
        patch: 25 6-bit pheromone codes (0..63), order as in the module docstring.
        hop_count: hops to the BS (BS = 0), or None for no route.
        energy_pct: residual energy En, percent (quantised to 0.01 %).
        il: interfering-link count IL.
        next_waypoint_cell: the cell of the sender's next waypoint, or None.
        mask: the sender's announced TC-Pipe mask, or None.
        neighbours: the per-neighbour list (empty unless next to an active route).
        monitoring_target: the sender is a target UAV circling the target that lies in its
            ``next_waypoint_cell`` (so that others leave that target to it).
        bs_seq: the freshest BS sequence number the sender knows (the BS: the number of
            this Hello, counting from 1), or 0 when it knows none; 0..2**32 - 1.
        planned_hop_count: hops to the BS over announced next waypoints (BS = 0), or None.
        planned_parent: the neighbour the planned hop count rests on (None for the BS and
            without a planned route).
        planned_seq: the BS sequence number the planned hop count rests on (0 without one).
        loiter_centre: the centre of the circle the sender loiters on, or None.
        loiter_radius_m: that circle's radius, metres (0 when not loitering; 0.1 m steps).
        planned_neighbours: the UAVs whose planned route counts for the sender (0..255).
    """

    node_id: int
    send_time_s: float
    position: Vec2
    velocity: Vec2
    patch_centre_cell: Cell
    patch: tuple[int, ...]
    hop_count: int | None
    energy_pct: float
    il: int
    next_waypoint_cell: Cell | None = None
    mask: MaskAnnouncement | None = None
    neighbours: tuple[NeighbourEntry, ...] = ()
    monitoring_target: bool = False
    bs_seq: int = 0
    planned_hop_count: int | None = None
    planned_parent: int | None = None
    planned_seq: int = 0
    loiter_centre: Vec2 | None = None
    loiter_radius_m: float = 0.0
    planned_neighbours: tuple[PlannedEntry, ...] = ()

    @staticmethod
    def size_for(n_neighbours: int, n_planned: int = 0) -> int:
        """Encoded size in bytes (header included) with ``n_neighbours`` neighbour entries
        and ``n_planned`` planned neighbours."""
        return (
            HEADER_SIZE
            + FIXED_BODY_SIZE
            + NEIGHBOUR_ENTRY_SIZE * n_neighbours
            + PLANNED_ENTRY_SIZE * n_planned
        )

    @property
    def encoded_size(self) -> int:
        """Encoded size in bytes, header included."""
        return self.size_for(len(self.neighbours), len(self.planned_neighbours))

    def patch_array(self) -> NDArray[np.uint8]:
        """The patch as a 5 x 5 array of codes indexed ``[dy + 2, dx + 2]`` (a new array)."""
        patch = self.patch
        if type(patch) is tuple and len(patch) == PATCH_CELLS:
            try:  # bytearray takes exactly the ints 0..255, and is writable
                codes = bytearray(patch)
            except (TypeError, ValueError):
                pass  # not all codes fit a byte: let numpy raise or convert as it does
            else:
                return np.ndarray((5, 5), _UINT8, codes)
        return np.array(patch, dtype=np.uint8).reshape(5, 5)

    def encode(self) -> bytes:
        """The whole packet (header + body). Raises WireFormatError for unencodable values."""
        try:
            data = self._encode_fast()
        except Exception:  # anything unexpected: the checked path raises the right error
            data = None
        return self._encode_checked() if data is None else data

    def _encode_fast(self) -> bytes | None:
        """:meth:`_encode_checked`'s bytes in one struct call, or None when a check fails.

        Every check of the field-by-field path is here, as a comparison (struct.pack itself
        rejects non-integers and out-of-range integers, with struct.error). Quantities must
        be Python floats or ints (anything else, numpy scalars included, takes the checked
        path), so the arithmetic here is plain float arithmetic: no numpy warnings twice.
        """
        position, velocity = self.position, self.velocity
        send_time_s, energy_pct = self.send_time_s, self.energy_pct
        pos_e, pos_n, vel_e, vel_n = position[0], position[1], velocity[0], velocity[1]
        plain = _PLAIN_NUMBERS
        if not (
            type(send_time_s) in plain
            and type(energy_pct) in plain
            and type(pos_e) in plain
            and type(pos_n) in plain
            and type(vel_e) in plain
            and type(vel_n) in plain
        ):
            return None
        send_time = send_time_s * 1000.0
        pos_e, pos_n, vel_e, vel_n = pos_e * 100.0, pos_n * 100.0, vel_e * 100.0, vel_n * 100.0
        energy_scaled = energy_pct * 100.0
        # A sum of finite floats is finite or inf (then a range check would fail anyway).
        if not _isfinite(send_time + pos_e + pos_n + vel_e + vel_n + energy_scaled):
            return None
        energy = round(energy_scaled)
        if not 0 <= energy <= 10000:
            return None
        hop = self.hop_count
        if hop is None:
            hop = HOP_INFINITE
        elif not 0 <= hop < HOP_INFINITE:
            return None
        next_wp = self.next_waypoint_cell
        if next_wp is None:
            wp_x = wp_y = CELL_NONE
        else:
            wp_x, wp_y = next_wp
            if not (0 <= wp_x < CELL_NONE and 0 <= wp_y < CELL_NONE):
                return None
        centre = self.patch_centre_cell
        if centre is None:
            c_x = c_y = CELL_NONE
        else:
            c_x, c_y = centre
            if not (0 <= c_x < CELL_NONE and 0 <= c_y < CELL_NONE):
                return None
        flags = 0
        if self.monitoring_target:
            if next_wp is None:
                return None
            flags = _FLAG_TARGET
        mask = self.mask
        mask_cell = None
        if mask is not None:
            flags |= _FLAG_MASK
            if mask.orientation == MaskOrientation.NORTH_SOUTH:
                flags |= _FLAG_MASK_NORTH_SOUTH
            mask_cell = mask.centre_cell
        if mask_cell is None:
            m_x = m_y = CELL_NONE
        else:
            m_x, m_y = mask_cell
            if not (0 <= m_x < CELL_NONE and 0 <= m_y < CELL_NONE):
                return None
        patch = _pack_codes(self.patch)
        if patch is None:
            return None
        planned = _planned_fields(self.planned_hop_count, self.planned_parent, self.planned_seq)
        if planned is None:
            return None
        loiter = _loiter_fields(self.loiter_centre, self.loiter_radius_m)
        if loiter is None:
            return None
        neighbours = self.neighbours
        count = len(neighbours)
        planned_nbs = self.planned_neighbours
        n_planned = len(planned_nbs)
        if count > 0xFF or n_planned > 0xFF:
            return None
        fields = [
            MAGIC,
            WIRE_VERSION,
            _HELLO_TYPE,
            FIXED_BODY_SIZE + NEIGHBOUR_ENTRY_SIZE * count + PLANNED_ENTRY_SIZE * n_planned,
            self.node_id,
            round(send_time),
            round(pos_e),
            round(pos_n),
            round(vel_e),
            round(vel_n),
            wp_x,
            wp_y,
            c_x,
            c_y,
            patch,
            hop,
            energy,
            self.il,
            flags,
            m_x,
            m_y,
            self.bs_seq,
            *planned,
            *loiter,
            n_planned,
            count,
        ]
        for nb in neighbours:
            llt_s, nb_energy_pct = nb.llt_s, nb.energy_pct
            if type(llt_s) not in plain or type(nb_energy_pct) not in plain:
                return None
            llt, nb_energy_scaled = llt_s * 10.0, nb_energy_pct * 100.0
            if not _isfinite(llt + nb_energy_scaled):
                return None
            nb_energy = round(nb_energy_scaled)
            if not 0 <= nb_energy <= 10000:
                return None
            fields += (
                nb.node_id,
                round(llt),
                nb_energy,
                nb.il,
                _FLAG_LINK_ACTIVE if nb.link_active else 0,
            )
        for entry in planned_nbs:
            e_x, e_y = entry.cell
            if not (0 <= e_x < CELL_NONE and 0 <= e_y < CELL_NONE) or entry.parent == PARENT_NONE:
                return None
            fields += (entry.node_id, e_x, e_y, entry.parent)
        key = (count, n_planned)
        layout = _PACKETS.get(key)
        if layout is None:
            layout = _PACKETS[key] = struct.Struct(
                _FIXED_FORMAT + _ENTRY_FORMAT * count + _PLANNED_FORMAT * n_planned
            )
        return layout.pack(*fields)

    def _encode_checked(self) -> bytes:
        """The reference encoder: field by field, each range-checked, naming the field."""
        w = Writer(_NAME)
        w.u16(self.node_id, "node_id")
        w.u32(fixed_point(self.send_time_s, 1000.0, _NAME, "send_time"), "send_time")
        w.i32(fixed_point(self.position[0], 100.0, _NAME, "position_e"), "position_e")
        w.i32(fixed_point(self.position[1], 100.0, _NAME, "position_n"), "position_n")
        w.i16(fixed_point(self.velocity[0], 100.0, _NAME, "velocity_e"), "velocity_e")
        w.i16(fixed_point(self.velocity[1], 100.0, _NAME, "velocity_n"), "velocity_n")
        _write_cell(w, self.next_waypoint_cell, "next_waypoint_cell")
        _write_cell(w, self.patch_centre_cell, "patch_centre_cell")
        w.raw(pack_patch(self.patch))
        hop = HOP_INFINITE if self.hop_count is None else self.hop_count
        if self.hop_count is not None and not 0 <= self.hop_count < HOP_INFINITE:
            raise WireFormatError(f"{_NAME}.hop_count: {self.hop_count} out of range 0..254")
        w.u8(hop, "hop_count")
        _write_energy(w, self.energy_pct, "energy")
        w.u8(self.il, "il")
        flags = 0
        if self.monitoring_target:
            if self.next_waypoint_cell is None:
                raise WireFormatError(f"{_NAME}.flags: a target UAV must announce its cell")
            flags |= _FLAG_TARGET
        if self.mask is not None:
            flags |= _FLAG_MASK
            if self.mask.orientation == MaskOrientation.NORTH_SOUTH:
                flags |= _FLAG_MASK_NORTH_SOUTH
        w.u8(flags, "flags")
        _write_cell(w, None if self.mask is None else self.mask.centre_cell, "mask_cell")
        w.u32(self.bs_seq, "bs_seq")
        _write_planned(w, self.planned_hop_count, self.planned_parent, self.planned_seq)
        _write_loiter(w, self.loiter_centre, self.loiter_radius_m)
        w.u8(len(self.planned_neighbours), "planned_count")
        w.u8(len(self.neighbours), "neighbour_count")
        for k, nb in enumerate(self.neighbours):
            f = f"neighbours[{k}]"
            w.u16(nb.node_id, f"{f}.node_id")
            w.u16(fixed_point(nb.llt_s, 10.0, _NAME, f"{f}.llt"), f"{f}.llt")
            _write_energy(w, nb.energy_pct, f"{f}.energy")
            w.u8(nb.il, f"{f}.il")
            w.u8(_FLAG_LINK_ACTIVE if nb.link_active else 0, f"{f}.flags")
        for k, entry in enumerate(self.planned_neighbours):
            f = f"planned_neighbours[{k}]"
            w.u16(entry.node_id, f"{f}.node_id")
            _write_cell(w, entry.cell, f"{f}.cell")
            if entry.parent == PARENT_NONE:
                raise WireFormatError(f"{_NAME}.{f}.parent: a planned neighbour names a parent")
            w.u16(entry.parent, f"{f}.parent")
        return frame(PacketType.HELLO, w.getvalue())

    @classmethod
    def decode(cls, data: bytes | bytearray | memoryview) -> Hello:
        """Parse a whole packet. Raises only WireFormatError."""
        if type(data) is bytes or type(data) is bytearray:
            hello = cls._decode_fast(data)
            if hello is not None:
                return hello
        return cls._decode_checked(data)

    @classmethod
    def _decode_fast(cls, data: bytes | bytearray) -> Hello | None:
        """:meth:`_decode_checked`'s Hello from one struct call, or None if any check fails
        (the checked path then names the problem)."""
        size = len(data)
        if size < HEADER_SIZE + FIXED_BODY_SIZE:
            return None
        (
            magic,
            version,
            packet_type,
            body_length,
            node_id,
            send_time,
            pos_e,
            pos_n,
            vel_e,
            vel_n,
            wp_x,
            wp_y,
            c_x,
            c_y,
            packed_patch,
            hop,
            energy,
            il,
            flags,
            m_x,
            m_y,
            bs_seq,
            p_hop,
            p_parent,
            p_seq,
            l_radius,
            l_e,
            l_n,
            n_planned,
            count,
        ) = _FIXED_PACKET.unpack_from(data)
        if (
            magic != MAGIC
            or version != WIRE_VERSION
            or packet_type != _HELLO_TYPE
            or body_length != size - HEADER_SIZE
            or body_length
            != FIXED_BODY_SIZE + NEIGHBOUR_ENTRY_SIZE * count + PLANNED_ENTRY_SIZE * n_planned
            or energy > 10000
            or flags & ~_FLAGS_KNOWN
            or c_x == CELL_NONE
            or c_y == CELL_NONE
            or not _planned_ok(p_hop, p_parent, p_seq)
            or (l_radius == 0 and (l_e != 0 or l_n != 0))
        ):
            return None
        next_wp: Cell | None = None
        if wp_x != CELL_NONE and wp_y != CELL_NONE:
            next_wp = (wp_x, wp_y)
        elif wp_x != wp_y or flags & _FLAG_TARGET:  # half none, or a target without a cell
            return None
        mask: MaskAnnouncement | None = None
        if flags & _FLAG_MASK:
            if m_x == CELL_NONE or m_y == CELL_NONE:
                return None
            orientation = (
                MaskOrientation.NORTH_SOUTH
                if flags & _FLAG_MASK_NORTH_SOUTH
                else MaskOrientation.EAST_WEST
            )
            mask = MaskAnnouncement((m_x, m_y), orientation)
        elif m_x != CELL_NONE or m_y != CELL_NONE or flags & _FLAG_MASK_NORTH_SOUTH:
            return None
        patch = _unpack_codes(packed_patch)
        if patch is None:
            return None
        entries = []
        planned_start = HEADER_SIZE + FIXED_BODY_SIZE + NEIGHBOUR_ENTRY_SIZE * count
        if count:
            for nb_id, llt, nb_energy, nb_il, nb_flags in _ENTRY.iter_unpack(
                data[HEADER_SIZE + FIXED_BODY_SIZE : planned_start]
            ):
                if nb_energy > 10000 or nb_flags & ~_FLAG_LINK_ACTIVE:
                    return None
                entries.append(
                    NeighbourEntry(nb_id, llt / 10.0, nb_energy / 100.0, nb_il, nb_flags == 1)
                )
        planned_entries = []
        if n_planned:
            for e_id, e_x, e_y, e_parent in _PLANNED.iter_unpack(data[planned_start:]):
                if e_x == CELL_NONE or e_y == CELL_NONE or e_parent == PARENT_NONE:
                    return None
                planned_entries.append(PlannedEntry(e_id, (e_x, e_y), e_parent))
        # Positional, in field order (one Hello per packet heard; keywords cost more).
        return cls(
            node_id,
            send_time / 1000.0,
            (pos_e / 100.0, pos_n / 100.0),
            (vel_e / 100.0, vel_n / 100.0),
            (c_x, c_y),
            patch,
            None if hop == HOP_INFINITE else hop,
            energy / 100.0,
            il,
            next_wp,
            mask,
            tuple(entries),
            (flags & _FLAG_TARGET) != 0,
            bs_seq,
            None if p_hop == HOP_INFINITE else p_hop,
            None if p_parent == PARENT_NONE else p_parent,
            p_seq,
            None if l_radius == 0 else (l_e / 100.0, l_n / 100.0),
            l_radius / 10.0,
            tuple(planned_entries),
        )

    @classmethod
    def _decode_checked(cls, data: bytes | bytearray | memoryview) -> Hello:
        """The reference decoder: field by field, raising WireFormatError naming the field."""
        r = Reader(unframe(data, PacketType.HELLO), _NAME)
        node_id = r.u16("node_id")
        send_time_s = r.u32("send_time") / 1000.0
        position = (r.i32("position_e") / 100.0, r.i32("position_n") / 100.0)
        velocity = (r.i16("velocity_e") / 100.0, r.i16("velocity_n") / 100.0)
        next_wp = _read_cell(r, "next_waypoint_cell")
        centre = _read_cell(r, "patch_centre_cell")
        if centre is None:
            raise r.error("patch_centre_cell", "must be a cell, not none")
        patch = unpack_patch(r.raw(PATCH_BYTES, "patch"))
        hop = r.u8("hop_count")
        energy = _read_energy(r, "energy")
        il = r.u8("il")
        flags = r.u8("flags")
        if flags & ~(_FLAG_MASK | _FLAG_MASK_NORTH_SOUTH | _FLAG_TARGET):
            raise r.error("flags", f"reserved bits set (0x{flags:02x})")
        if flags & _FLAG_TARGET and next_wp is None:
            raise r.error("flags", "target UAV flag without a next-waypoint cell")
        mask_cell = _read_cell(r, "mask_cell")
        mask: MaskAnnouncement | None = None
        if flags & _FLAG_MASK:
            if mask_cell is None:
                raise r.error("mask_cell", "mask flag set but no cell")
            orientation = (
                MaskOrientation.NORTH_SOUTH
                if flags & _FLAG_MASK_NORTH_SOUTH
                else MaskOrientation.EAST_WEST
            )
            mask = MaskAnnouncement(mask_cell, orientation)
        elif mask_cell is not None or flags & _FLAG_MASK_NORTH_SOUTH:
            raise r.error("mask_cell", "mask fields set without the mask flag")
        bs_seq = r.u32("bs_seq")
        p_hop = r.u8("planned_hop_count")
        p_parent = r.u16("planned_parent")
        p_seq = r.u32("planned_seq")
        if not _planned_ok(p_hop, p_parent, p_seq):
            raise r.error(
                "planned_parent",
                f"hop {p_hop}, parent {p_parent}, seq {p_seq} is not a canonical planned route",
            )
        l_radius = r.u16("loiter_radius")
        l_e, l_n = r.i32("loiter_centre_e"), r.i32("loiter_centre_n")
        if l_radius == 0 and (l_e != 0 or l_n != 0):
            raise r.error("loiter_centre", "a centre without a loiter radius")
        n_planned = r.u8("planned_count")
        count = r.u8("neighbour_count")
        entries = []
        for k in range(count):
            f = f"neighbours[{k}]"
            nb_id = r.u16(f"{f}.node_id")
            llt = r.u16(f"{f}.llt") / 10.0
            nb_energy = _read_energy(r, f"{f}.energy")
            nb_il = r.u8(f"{f}.il")
            nb_flags = r.u8(f"{f}.flags")
            if nb_flags & ~_FLAG_LINK_ACTIVE:
                raise r.error(f"{f}.flags", f"reserved bits set (0x{nb_flags:02x})")
            entries.append(
                NeighbourEntry(nb_id, llt, nb_energy, nb_il, bool(nb_flags & _FLAG_LINK_ACTIVE))
            )
        planned_entries = []
        for k in range(n_planned):
            f = f"planned_neighbours[{k}]"
            e_id = r.u16(f"{f}.node_id")
            cell = _read_cell(r, f"{f}.cell")
            if cell is None:
                raise r.error(f"{f}.cell", "must be a cell, not none")
            e_parent = r.u16(f"{f}.parent")
            if e_parent == PARENT_NONE:
                raise r.error(f"{f}.parent", "a planned neighbour names a parent")
            planned_entries.append(PlannedEntry(e_id, cell, e_parent))
        r.done()
        return cls(
            node_id=node_id,
            send_time_s=send_time_s,
            position=position,
            velocity=velocity,
            patch_centre_cell=centre,
            patch=patch,
            hop_count=None if hop == HOP_INFINITE else hop,
            energy_pct=energy,
            il=il,
            next_waypoint_cell=next_wp,
            mask=mask,
            neighbours=tuple(entries),
            monitoring_target=bool(flags & _FLAG_TARGET),
            bs_seq=bs_seq,
            planned_hop_count=None if p_hop == HOP_INFINITE else p_hop,
            planned_parent=None if p_parent == PARENT_NONE else p_parent,
            planned_seq=p_seq,
            loiter_centre=None if l_radius == 0 else (l_e / 100.0, l_n / 100.0),
            loiter_radius_m=l_radius / 10.0,
            planned_neighbours=tuple(planned_entries),
        )


def patch_from_array(codes: NDArray[np.integer]) -> tuple[int, ...]:
    """A 5 x 5 code array (``[dy + 2, dx + 2]``) as the Hello's 25-tuple."""
    arr = np.asarray(codes)
    if arr.shape != (5, 5):
        raise ValueError(f"patch_from_array: shape {arr.shape} != (5, 5)")
    if arr.dtype.kind in "iu":  # tolist() gives the same Python ints as int() on each
        return tuple(arr.ravel().tolist())
    return tuple(int(v) for v in arr.ravel())


def pack_patch(codes: tuple[int, ...]) -> bytes:
    """25 six-bit codes, MSB first, into 19 bytes (the last 2 bits zero)."""
    packed = _pack_codes(codes)
    return _pack_patch_checked(codes) if packed is None else packed


def unpack_patch(data: bytes) -> tuple[int, ...]:
    """Inverse of :func:`pack_patch`; raises WireFormatError if the pad bits are set."""
    acc = int.from_bytes(data, "big")
    if acc & 0b11:
        raise WireFormatError(f"{_NAME}.patch: padding bits not zero")
    if len(data) == PATCH_BYTES:
        return _codes_of(acc >> 2)
    # Another length: the low 150 bits, as ever (the bit tricks assume nothing above them).
    acc >>= 2
    return tuple((acc >> (6 * (PATCH_CELLS - 1 - k))) & 0x3F for k in range(PATCH_CELLS))


def _pack_codes(codes: Sequence[int]) -> bytes | None:
    """:func:`pack_patch` without its error messages: None for anything it would reject.

    ``bytes()`` converts exactly what ``operator.index`` accepts (for a tuple or list; other
    sequences, such as arrays, are left to the checked path), and an int of those bytes has a
    top bit set in some byte iff a code exceeds 63; the SWAR steps then pack it.
    """
    if (type(codes) is not tuple and type(codes) is not list) or len(codes) != PATCH_CELLS:
        return None
    try:
        one_per_byte = bytes(codes)
    except (TypeError, ValueError):
        return None
    acc = int.from_bytes(one_per_byte, "big")
    if acc & _CODE_HIGH_BITS:
        return None
    for shift, high, low in _PACK_STEPS:
        acc = ((acc & high) >> shift) | (acc & low)
    return (acc << 2).to_bytes(PATCH_BYTES, "big")


def _unpack_codes(data: bytes) -> tuple[int, ...] | None:
    """The 25 codes in a 19-byte patch field, or None if its two padding bits are set."""
    acc = int.from_bytes(data, "big")
    return None if acc & 0b11 else _codes_of(acc >> 2)


def _codes_of(acc: int) -> tuple[int, ...]:
    """The 25 codes packed MSB first in the 150-bit ``acc`` (nothing above those bits)."""
    for shift, high, low in _UNPACK_STEPS:
        acc = ((acc & high) << shift) | (acc & low)
    return tuple(acc.to_bytes(PATCH_CELLS, "big"))


def _pack_patch_checked(codes: tuple[int, ...]) -> bytes:
    """The reference :func:`pack_patch`: one code at a time, naming the first bad one."""
    if len(codes) != PATCH_CELLS:
        raise WireFormatError(f"{_NAME}.patch: {len(codes)} codes, need {PATCH_CELLS}")
    acc = 0
    for k, code in enumerate(codes):  # 25 values: a fixed-size field, not a grid loop
        try:
            c = operator.index(code)  # numpy uint8 would overflow the shift below
        except TypeError:
            raise WireFormatError(
                f"{_NAME}.patch: code {code!r} at {k} is not an integer"
            ) from None
        if not 0 <= c <= 63:
            raise WireFormatError(f"{_NAME}.patch: code {c} at {k} out of range 0..63")
        acc = (acc << 6) | c
    return (acc << 2).to_bytes(PATCH_BYTES, "big")


def _write_cell(w: Writer, cell: Cell | None, field: str) -> None:
    if cell is None:
        w.u8(CELL_NONE, f"{field}.ix")
        w.u8(CELL_NONE, f"{field}.iy")
        return
    ix, iy = cell
    for name, v in (("ix", ix), ("iy", iy)):
        if not 0 <= v < CELL_NONE:
            raise WireFormatError(f"{_NAME}.{field}.{name}: {v} out of range 0..254")
    w.u8(ix, f"{field}.ix")
    w.u8(iy, f"{field}.iy")


def _read_cell(r: Reader, field: str) -> Cell | None:
    ix = r.u8(f"{field}.ix")
    iy = r.u8(f"{field}.iy")
    if ix == CELL_NONE and iy == CELL_NONE:
        return None
    if ix == CELL_NONE or iy == CELL_NONE:
        raise r.error(field, f"({ix}, {iy}) is half none")
    return (ix, iy)


def _write_energy(w: Writer, pct: float, field: str) -> None:
    v = fixed_point(pct, 100.0, _NAME, field)
    if not 0 <= v <= 10000:
        raise WireFormatError(f"{_NAME}.{field}: {pct} % out of range 0..100")
    w.u16(v, field)


def _read_energy(r: Reader, field: str) -> float:
    v = r.u16(field)
    if v > 10000:
        raise r.error(field, f"{v / 100.0} % out of range 0..100")
    return v / 100.0


def _planned_ok(hop: int, parent: int, seq: int) -> bool:
    """Whether wire values of the planned route are canonical (see the module docstring)."""
    if hop == HOP_INFINITE:
        return parent == PARENT_NONE and seq == 0
    if hop == 0:
        return parent == PARENT_NONE
    return parent != PARENT_NONE


def _planned_fields(hop: int | None, parent: int | None, seq: int) -> tuple[int, int, int] | None:
    """Wire values of the planned route, or None if they are not canonical or do not fit."""
    h = HOP_INFINITE if hop is None else hop
    p = PARENT_NONE if parent is None else parent
    if type(h) is not int or type(p) is not int or type(seq) is not int:
        return None
    if not (0 <= h <= HOP_INFINITE and 0 <= p <= PARENT_NONE and 0 <= seq <= 0xFFFFFFFF):
        return None
    if (hop is not None and h == HOP_INFINITE) or (parent is not None and p == PARENT_NONE):
        return None  # 255 and 0xffff are the wire's "none", not values
    return (h, p, seq) if _planned_ok(h, p, seq) else None


def _loiter_fields(centre: Vec2 | None, radius_m: float) -> tuple[int, int, int] | None:
    """Wire values of the loiter circle, or None if they do not fit (or are not canonical)."""
    if centre is None:
        return (0, 0, 0) if radius_m == 0 else None
    if type(radius_m) not in _PLAIN_NUMBERS:
        return None
    e, n = centre
    if type(e) not in _PLAIN_NUMBERS or type(n) not in _PLAIN_NUMBERS:
        return None
    r, ce, cn = radius_m * 10.0, e * 100.0, n * 100.0
    if not _isfinite(r + ce + cn):
        return None
    r_q, e_q, n_q = round(r), round(ce), round(cn)
    if not (1 <= r_q <= 0xFFFF and -(2**31) <= e_q < 2**31 and -(2**31) <= n_q < 2**31):
        return None
    return (r_q, e_q, n_q)


def _write_planned(w: Writer, hop: int | None, parent: int | None, seq: int) -> None:
    if hop is not None and not 0 <= hop < HOP_INFINITE:
        raise WireFormatError(f"{_NAME}.planned_hop_count: {hop} out of range 0..254")
    if parent is not None and not 0 <= parent < PARENT_NONE:
        raise WireFormatError(f"{_NAME}.planned_parent: {parent} out of range 0..65534")
    h = HOP_INFINITE if hop is None else hop
    p = PARENT_NONE if parent is None else parent
    w.u8(h, "planned_hop_count")
    w.u16(p, "planned_parent")
    w.u32(seq, "planned_seq")
    if not _planned_ok(h, p, seq):
        raise WireFormatError(
            f"{_NAME}.planned_parent: hop {hop}, parent {parent}, seq {seq} is not canonical "
            "(no route: no parent and seq 0; the BS: no parent; else a parent)"
        )


def _write_loiter(w: Writer, centre: Vec2 | None, radius_m: float) -> None:
    if centre is None:
        if radius_m != 0:
            raise WireFormatError(f"{_NAME}.loiter_radius: {radius_m} m without a centre")
        w.u16(0, "loiter_radius")
        w.i32(0, "loiter_centre_e")
        w.i32(0, "loiter_centre_n")
        return
    radius = fixed_point(radius_m, 10.0, _NAME, "loiter_radius")
    if not 1 <= radius <= 0xFFFF:
        raise WireFormatError(f"{_NAME}.loiter_radius: {radius_m} m out of range 0.1..6553.5")
    w.u16(radius, "loiter_radius")
    w.i32(fixed_point(centre[0], 100.0, _NAME, "loiter_centre_e"), "loiter_centre_e")
    w.i32(fixed_point(centre[1], 100.0, _NAME, "loiter_centre_n"), "loiter_centre_n")
