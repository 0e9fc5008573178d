"""Hello wire format: round trips, exact sizes, pinned vectors, errors and a fuzzed decoder."""

from __future__ import annotations

import functools
import math
import re
import warnings
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uav_agent.mesh.hello import (
    Hello,
    MaskAnnouncement,
    NeighbourEntry,
    PlannedEntry,
    _pack_patch_checked,
    pack_patch,
    patch_from_array,
    unpack_patch,
)
from uav_agent.mesh.packet_types import (
    HEADER_SIZE,
    PacketHeader,
    PacketType,
    WireFormatError,
    peek_type,
)
from uav_agent.mobility.grid import Grid
from uav_agent.mobility.mask import MaskOrientation
from uav_agent.mobility.pheromone import PheromoneMap

FULL = Hello(
    node_id=7,
    send_time_s=123.456,
    position=(3012.34, 1500.5),
    velocity=(-20.0, 0.25),
    patch_centre_cell=(30, 15),
    patch=tuple(range(25)),
    hop_count=3,
    energy_pct=87.65,
    il=4,
    next_waypoint_cell=(32, 17),
    mask=MaskAnnouncement((30, 15), MaskOrientation.NORTH_SOUTH),
    neighbours=(NeighbourEntry(12, 45.6, 55.5, 2, True),),
    bs_seq=16909060,
    planned_hop_count=2,
    planned_parent=12,
    planned_seq=16909060,
    loiter_centre=(3000.0, 1450.25),
    loiter_radius_m=120.5,
    planned_neighbours=(PlannedEntry(12, (31, 14), 0),),
)
# Worked field by field in docs/wire-format.md.
FULL_HEX = (
    "5003010055"  # header: magic, version 3, HELLO, body 85 bytes
    "0007"  # node id 7
    "0001e240"  # send time 123456 ms
    "000498b2"
    "00024a22"  # position 301234 cm, 150050 cm
    "f830"
    "0019"  # velocity -2000 cm/s, 25 cm/s
    "2011"  # next-waypoint cell (32, 17)
    "1e0f"  # patch centre (30, 15)
    "00108310518720928b30d38f41149351559760"  # codes 0..24, 6 bits each
    "03"  # hop count 3
    "223d"  # En 8765 = 87.65 %
    "04"  # IL 4
    "03"  # flags: mask, north-south
    "1e0f"  # mask centre (30, 15)
    "01020304"  # BS sequence number 16909060
    "02"  # planned hop count 2
    "000c"  # planned parent 12
    "01020304"  # planned sequence number 16909060
    "04b5"  # loiter radius 1205 dm = 120.5 m
    "000493e0"
    "00023681"  # loiter centre 300000 cm, 145025 cm
    "01"  # one planned entry
    "01"  # one neighbour entry
    "000c"
    "01c8"
    "15ae"
    "02"
    "01"  # id 12, LLT 45.6 s, En 55.5 %, IL 2, link active
    "000c"
    "1f0e"
    "0000"  # planned entry: id 12, next-waypoint cell (31, 14), parent 0 (the BS)
)

MINIMAL = Hello(
    node_id=1,
    send_time_s=0.0,
    position=(0.0, 0.0),
    velocity=(0.0, 0.0),
    patch_centre_cell=(0, 0),
    patch=(0,) * 25,
    hop_count=None,
    energy_pct=100.0,
    il=0,
)
MINIMAL_HEX = (
    "5003010047"
    "0001"
    "00000000"
    "00000000"
    "00000000"
    "0000"
    "0000"
    "ffff"  # no next waypoint
    "0000" + "00" * 19 + "ff"  # no route
    "2710"  # 100.00 %
    "00"
    "00"
    "ffff"  # no mask
    "00000000"  # no BS sequence number known
    "ff"
    "ffff"
    "00000000"  # no planned route
    "0000"
    "00000000"
    "00000000"  # not loitering
    "00"  # no planned entries
    "00"  # no neighbour entries
)


def test_pinned_vectors() -> None:
    assert FULL.encode().hex() == FULL_HEX
    assert MINIMAL.encode().hex() == MINIMAL_HEX
    assert Hello.decode(bytes.fromhex(FULL_HEX)) == FULL
    assert Hello.decode(bytes.fromhex(MINIMAL_HEX)) == MINIMAL


def test_docs_quote_the_pinned_vectors() -> None:
    doc = (Path(__file__).parents[2] / "docs" / "wire-format.md").read_text(encoding="utf-8")
    blocks = re.findall(r"^```\n([0-9a-f]+)\n```$", doc, flags=re.MULTILINE)
    assert blocks == [MINIMAL_HEX, FULL_HEX]


def test_exact_sizes() -> None:
    assert len(MINIMAL.encode()) == 76 == Hello.size_for(0) == MINIMAL.encoded_size
    assert len(FULL.encode()) == 90 == Hello.size_for(1, 1) == FULL.encoded_size
    many = replace(FULL, neighbours=FULL.neighbours * 10, planned_neighbours=())
    assert len(many.encode()) == 76 + 8 * 10 == many.encoded_size


def test_round_trip_east_west_mask_and_inactive_link() -> None:
    h = replace(
        FULL,
        mask=MaskAnnouncement((59, 0), MaskOrientation.EAST_WEST),
        neighbours=(NeighbourEntry(65535, 6553.5, 0.0, 255, False),),
        hop_count=0,
        position=(-250.5, 6100.01),
    )
    assert Hello.decode(h.encode()) == h


def test_patch_packing_by_hand() -> None:
    # The first code occupies the top 6 bits of byte 0; the 25th, bits 144-149, which
    # is bits 7..2 of byte 18 -> code 1 at the end is 0b00000100.
    codes = (63,) + (0,) * 23 + (1,)
    packed = pack_patch(codes)
    assert len(packed) == 19
    assert packed[0] == 0xFC and packed[18] == 0x04 and sum(packed[1:18]) == 0
    assert unpack_patch(packed) == codes


def test_patch_from_pheromone_map() -> None:
    m = PheromoneMap(Grid())
    m.deposit((31, 16))  # dx = +1, dy = +1 from (30, 15)
    patch = patch_from_array(m.extract_patch((30, 15)))
    assert patch.index(63) == 5 * 3 + 3
    h = replace(MINIMAL, patch=patch, patch_centre_cell=(30, 15))
    assert Hello.decode(h.encode()).patch_array()[3, 3] == 63


def test_peek_type_and_header() -> None:
    assert peek_type(FULL.encode()) == PacketType.HELLO
    assert PacketHeader.decode(FULL.encode()).body_length == 85
    assert HEADER_SIZE == 5


# --- decoding errors --------------------------------------------------------------------


def corrupt(hex_str: str, offset: int, *values: int) -> bytes:
    b = bytearray.fromhex(hex_str)
    b[offset : offset + len(values)] = bytes(values)
    return bytes(b)


B = HEADER_SIZE  # body offsets below are relative to the body


@pytest.mark.parametrize(
    ("data", "field"),
    [
        (b"", "Header"),
        (bytes.fromhex(MINIMAL_HEX)[:-1], "Header.body_length"),
        (bytes.fromhex(MINIMAL_HEX) + b"\x00", "Header.body_length"),
        (corrupt(MINIMAL_HEX, 0, 0x51), "Header.magic"),
        (corrupt(MINIMAL_HEX, 1, 1), "Header.version"),  # version 1 (no planned route)
        (corrupt(MINIMAL_HEX, 1, 2), "Header.version"),  # version 2 (RREQ without circle)
        (corrupt(MINIMAL_HEX, 1, 4), "Header.version"),
        (corrupt(MINIMAL_HEX, 2, 0), "Header.type"),
        (corrupt(MINIMAL_HEX, 2, 2), "HELLO: header type is RREQ"),
        (corrupt(MINIMAL_HEX, B + 18, 0x00), "Hello.next_waypoint_cell"),  # (0, 255)
        (corrupt(MINIMAL_HEX, B + 20, 0xFF), "Hello.patch_centre_cell"),
        (corrupt(MINIMAL_HEX, B + 40, 0x01), "Hello.patch"),  # pad bits
        (corrupt(MINIMAL_HEX, B + 42, 0x27 + 1), "Hello.energy"),  # 10000 + 256
        (corrupt(MINIMAL_HEX, B + 45, 0x04), "Hello.flags"),
        (corrupt(MINIMAL_HEX, B + 45, 0x01), "Hello.mask_cell"),  # flag without cell
        (corrupt(MINIMAL_HEX, B + 46, 0x00, 0x00), "Hello.mask_cell"),  # cell, no flag
        (corrupt(MINIMAL_HEX, B + 45, 0x02), "Hello.mask_cell"),  # orientation, no flag
        (corrupt(MINIMAL_HEX, B + 46, 0x00), "Hello.mask_cell"),  # (0, 255): half none
        (corrupt(FULL_HEX, B + 78, 0x02), "Hello.neighbours[0].flags"),
        (corrupt(MINIMAL_HEX, B + 53, 0x00, 0x07), "Hello.planned_parent"),  # no route, parent
        (corrupt(MINIMAL_HEX, B + 52, 0x02), "Hello.planned_parent"),  # a route, no parent
        (corrupt(MINIMAL_HEX, B + 55, 0x00, 0x00, 0x00, 0x09), "Hello.planned_parent"),  # seq
        (corrupt(MINIMAL_HEX, B + 61, 0x00, 0x00, 0x00, 0x01), "Hello.loiter_centre"),
        (corrupt(FULL_HEX, B + 81, 0x00, 0xFF), "Hello.planned_neighbours[0].cell"),
        (corrupt(FULL_HEX, B + 83, 0xFF, 0xFF), "Hello.planned_neighbours[0].parent"),
    ],
)
def test_bad_bytes_raise_wire_format_error_naming_field(data: bytes, field: str) -> None:
    with pytest.raises(WireFormatError) as info:
        Hello.decode(data)
    msg = str(info.value)
    assert msg.startswith(field)
    assert "\n" not in msg


def test_truncated_body_with_consistent_header_names_field() -> None:
    body = bytes.fromhex(MINIMAL_HEX)[B : B + 10]
    data = PacketHeader(PacketType.HELLO, len(body)).encode() + body
    with pytest.raises(WireFormatError, match=r"^Hello\.position_n: truncated"):
        Hello.decode(data)


def test_body_ending_inside_bs_seq_names_it() -> None:
    body = bytes.fromhex(MINIMAL_HEX)[B : B + 50]  # bs_seq occupies body bytes 48..51
    data = PacketHeader(PacketType.HELLO, len(body)).encode() + body
    with pytest.raises(WireFormatError, match=r"^Hello\.bs_seq: truncated"):
        Hello.decode(data)


def test_bs_seq_sits_before_the_neighbour_count() -> None:
    data = bytearray(replace(MINIMAL, bs_seq=0xFFFFFFFE).encode())
    assert data[B + 48 : B + 53].hex() == "fffffffeff"  # then the planned hop count
    data[B + 70] = 1  # the neighbour count byte, at body offset 70
    with pytest.raises(WireFormatError, match=r"^Hello\.neighbours\[0\]\.node_id: truncated"):
        Hello.decode(bytes(data))


def test_planned_count_beyond_body_is_truncation() -> None:
    data = bytearray.fromhex(MINIMAL_HEX)
    data[-2] = 1  # claims one planned entry, has none
    with pytest.raises(WireFormatError, match=r"^Hello\.planned_neighbours\[0\]\.node_id"):
        Hello.decode(bytes(data))


def test_planned_route_round_trips_in_its_canonical_forms() -> None:
    bs = replace(MINIMAL, hop_count=0, planned_hop_count=0, planned_seq=7)
    routed = replace(MINIMAL, planned_hop_count=254, planned_parent=65534, planned_seq=2**32 - 1)
    loiter = replace(MINIMAL, loiter_centre=(-21474836.48, 21474836.47), loiter_radius_m=6553.5)
    entries = tuple(PlannedEntry(k, (k % 60, 59), 65534) for k in range(255))
    many = replace(MINIMAL, planned_neighbours=entries)
    for h in (bs, routed, loiter, many):
        assert Hello.decode(h.encode()) == h
        assert len(h.encode()) == h.encoded_size


@pytest.mark.parametrize(
    "changes",
    [
        {"planned_hop_count": None, "planned_parent": 3},  # no route names no parent
        {"planned_hop_count": None, "planned_seq": 1},  # ... and no sequence number
        {"planned_hop_count": 0, "planned_parent": 3},  # the BS has no parent
        {"planned_hop_count": 2},  # a route names its parent
        {"planned_hop_count": 255, "planned_parent": 1},  # 255 is the wire's "none"
        {"planned_hop_count": 1, "planned_parent": 0xFFFF},  # 0xffff is the wire's "none"
        {"loiter_radius_m": 50.0},  # a radius without a centre
        {"loiter_centre": (1.0, 2.0)},  # a centre without a radius
        {"loiter_centre": (1.0, 2.0), "loiter_radius_m": 7000.0},  # radius over u16 dm
        {"loiter_centre": (3e7, 2.0), "loiter_radius_m": 50.0},  # centre over i32 cm
        {"planned_neighbours": (PlannedEntry(3, (1, 2), 0xFFFF),)},  # an entry names a parent
    ],
)
def test_non_canonical_planned_fields_refuse_to_encode(changes: dict[str, Any]) -> None:
    with pytest.raises(WireFormatError, match=r"^Hello\.(planned|loiter)"):
        replace(MINIMAL, **changes).encode()


def test_neighbour_count_beyond_body_is_truncation() -> None:
    data = bytearray.fromhex(MINIMAL_HEX)
    data[-1] = 3  # claims 3 entries, has none
    with pytest.raises(WireFormatError, match=r"^Hello\.neighbours\[0\]\.node_id: truncated"):
        Hello.decode(bytes(data))


# --- encoding errors --------------------------------------------------------------------


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"hop_count": 255}, "Hello.hop_count"),
        ({"node_id": 70000}, "Hello.node_id"),
        ({"patch_centre_cell": (255, 0)}, "Hello.patch_centre_cell.ix"),
        ({"patch": (64,) + (0,) * 24}, "Hello.patch"),
        ({"patch": (0,) * 24}, "Hello.patch"),
        ({"position": (math.nan, 0.0)}, "Hello.position_e"),
        ({"velocity": (400.0, 0.0)}, "Hello.velocity_e"),
        ({"energy_pct": 100.5}, "Hello.energy"),
        ({"send_time_s": -1.0}, "Hello.send_time"),
        ({"il": 2.5}, "Hello.il"),
        ({"bs_seq": 2**32}, "Hello.bs_seq"),
        ({"bs_seq": -1}, "Hello.bs_seq"),
        ({"bs_seq": 1.0}, "Hello.bs_seq"),
    ],
)
def test_unencodable_values_raise_wire_format_error(change: dict[str, Any], field: str) -> None:
    h = replace(MINIMAL, **change)
    with pytest.raises(WireFormatError) as info:
        h.encode()
    assert str(info.value).startswith(field)


# --- properties -------------------------------------------------------------------------


def _check_decoder(data: bytes) -> None:
    """Decoding either fails with WireFormatError or is canonical (re-encodes exactly)."""
    try:
        h = Hello.decode(data)
    except WireFormatError:
        return
    assert h.encode() == data


@settings(max_examples=1000, deadline=None)
@given(st.binary(max_size=160))
def test_fuzz_random_bytes(data: bytes) -> None:
    _check_decoder(data)


@settings(max_examples=1000, deadline=None)
@given(st.binary(min_size=40, max_size=120))
def test_fuzz_bodies_behind_a_valid_header(body: bytes) -> None:
    _check_decoder(PacketHeader(PacketType.HELLO, len(body)).encode() + body)


@settings(max_examples=1000, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 65), st.integers(0, 255)), min_size=1, max_size=4))
def test_fuzz_mutations_of_a_valid_packet(edits: list[tuple[int, int]]) -> None:
    data = bytearray.fromhex(FULL_HEX)
    for offset, value in edits:
        data[offset] = value
    _check_decoder(bytes(data))


cells = st.tuples(st.integers(0, 254), st.integers(0, 254))
entries = st.builds(
    NeighbourEntry,
    node_id=st.integers(0, 0xFFFF),
    llt_s=st.integers(0, 0xFFFF).map(lambda k: k / 10),
    energy_pct=st.integers(0, 10000).map(lambda k: k / 100),
    il=st.integers(0, 255),
    link_active=st.booleans(),
)
hellos = st.builds(
    Hello,
    node_id=st.integers(0, 0xFFFF),
    send_time_s=st.integers(0, 0xFFFFFFFF).map(lambda k: k / 1000),
    position=st.tuples(*[st.integers(-(2**31), 2**31 - 1).map(lambda k: k / 100)] * 2),
    velocity=st.tuples(*[st.integers(-(2**15), 2**15 - 1).map(lambda k: k / 100)] * 2),
    patch_centre_cell=cells,
    patch=st.lists(st.integers(0, 63), min_size=25, max_size=25).map(tuple),
    hop_count=st.none() | st.integers(0, 254),
    energy_pct=st.integers(0, 10000).map(lambda k: k / 100),
    il=st.integers(0, 255),
    next_waypoint_cell=st.none() | cells,
    mask=st.none() | st.builds(MaskAnnouncement, cells, st.sampled_from(MaskOrientation)),
    neighbours=st.lists(entries, max_size=5).map(tuple),
    bs_seq=st.integers(0, 0xFFFFFFFF),
)


@settings(max_examples=300, deadline=None)
@given(hellos)
def test_round_trip_property(h: Hello) -> None:
    data = h.encode()
    assert len(data) == h.encoded_size
    assert Hello.decode(data) == h


# --- fast paths against the field-by-field reference codec ------------------------------
# encode() and decode() try a one-struct-call fast path and fall back to _encode_checked /
# _decode_checked (the Writer/Reader codec) when a cheap check fails. Whatever the input,
# the result, or the exception and its message, must be the reference's. The strategies
# aim at the edges: values either side of each field's limits, and single bytes of a valid
# packet set to the values that its checks care about.


def outcome(fn: Any) -> tuple[Any, ...]:
    """("ok", repr of the value) or ("error", exception type, message); repr shows types."""
    try:
        return ("ok", repr(fn()))
    except Exception as exc:
        return ("error", type(exc).__name__, str(exc))


# Bases for the edits below: every flag and "none" combination the checks look at.
_BASES = [
    MINIMAL,
    FULL,
    replace(FULL, monitoring_target=True, mask=None, neighbours=()),
    replace(
        MINIMAL,
        mask=MaskAnnouncement((0, 254), MaskOrientation.EAST_WEST),
        neighbours=(
            NeighbourEntry(1, 0.0, 0.0, 0, False),
            NeighbourEntry(2, 0.1, 100.0, 255, True),
        ),
    ),
]
_BYTE_VALUES = [0, 1, 2, 3, 4, 5, 6, 7, 8, 0x10, 0x27, 0x28, 0x7F, 0x80, 0xFE, 0xFF]


@pytest.mark.parametrize("base", _BASES, ids=range(len(_BASES)))
def test_decode_fast_path_matches_reference_for_every_single_byte_edit(base: Hello) -> None:
    packet = base.encode()
    for offset in range(len(packet)):
        for value in _BYTE_VALUES:
            data = bytearray(packet)
            data[offset] = value
            for buf in (bytes(data), data):
                fast = outcome(functools.partial(Hello.decode, buf))
                assert fast == outcome(functools.partial(Hello._decode_checked, buf)), (
                    offset,
                    value,
                )


@st.composite
def _edited_packets(draw: st.DrawFn) -> bytes:
    """A valid packet with a few bytes changed."""
    data = bytearray(draw(st.sampled_from(_BASES) | hellos).encode())
    for _ in range(draw(st.integers(1, 3))):
        offset = draw(st.integers(0, len(data) - 1))
        data[offset] = draw(st.sampled_from(_BYTE_VALUES) | st.integers(0, 255))
    return bytes(data)


def _behind_header(body: bytes) -> bytes:
    return PacketHeader(PacketType.HELLO, len(body)).encode() + body


@settings(max_examples=1000, deadline=None)
@given(
    st.one_of(
        _edited_packets(),
        hellos.map(lambda h: h.encode()),
        st.binary(max_size=120),
        st.binary(min_size=40, max_size=100).map(_behind_header),
    ),
    st.sampled_from([bytes, bytearray, memoryview]),
)
def test_decode_fast_path_matches_reference(data: bytes, kind: Any) -> None:
    buf = kind(data)
    assert outcome(lambda: Hello.decode(buf)) == outcome(lambda: Hello._decode_checked(buf))


# Values at, just inside and just past each field's limits, and of the wrong kind.
_ODD: list[Any] = [None, True, 2.5, np.uint8(7), np.int64(7), np.float64(1.5), math.nan, "1"]
_U8: list[Any] = [0, 254, 255, 256, -1, np.uint8(255)]
_U16: list[Any] = [0, 65535, 65536, -1, np.uint16(65535)]
_CELLS: list[Any] = [None, (0, 0), (254, 254), (255, 0), (0, 255), (255, 255), (-1, 3)]
_CELLS += [(3, 256), (2.0, 3), (np.uint8(4), 5), (1, 2, 3), (1,)]
_ENERGIES: list[Any] = [0.0, -0.0, 100.0, 100.004, 100.005, 100.006, -0.004, -0.005, -0.006]
_ENERGIES += [1e300, math.inf, math.nan, 50, np.float64(50.0), np.float32(3e38), None]
_FIELD_EDGES: dict[str, list[Any]] = {
    "node_id": _U16 + _ODD,
    "send_time_s": [
        *(0.0, -0.0, -0.0004, -0.0005, -0.0006, 4294967.295, 4294967.2955, 4294967.296),
        *(math.inf, -math.inf, 10**20, 10**400, np.float32(1.5), np.float32(3e38), *_ODD),
    ],
    "position": [(21474836.47, 0.0), (21474836.475, 0.0), (-21474836.48, 0.0), (0.0, 1e300)]
    + [(-21474836.485, 0.0), (0, 0), (np.float64(2.5), 1.0), (1.0, math.inf), (1.0,)]
    + [(v, 0.0) for v in _ODD],
    "velocity": [(327.67, 0.0), (327.675, 0.0), (-327.68, 0.0), (-327.685, 0.0), (0.0, 327.68)]
    + [(-327.6849, 0.0), (np.float32(1.0), 0.0), (0.0, math.nan)]
    + [(v, 0.0) for v in _ODD],
    "patch_centre_cell": _CELLS,
    "hop_count": [None, 0, 254, 255, 256, -1, np.uint8(3), *_ODD],
    "energy_pct": _ENERGIES + _ODD,
    "il": _U8 + _ODD,
    "next_waypoint_cell": _CELLS,
    "mask": [None, MaskAnnouncement((1, 1), 3)]  # type: ignore[arg-type]  # 3: no orientation
    + [MaskAnnouncement(c, o) for c in _CELLS for o in MaskOrientation],
    "monitoring_target": [True, False, 0, 2, None],
    "bs_seq": [0, 2**32 - 1, 2**32, -1, np.uint32(5), *_ODD],
    "neighbours": [(NeighbourEntry(1, 1.0, 1.0, 1, True),) * n for n in (0, 1, 255, 256)],
}
_ENTRY_EDGES: dict[str, list[Any]] = {
    "node_id": _U16 + _ODD,
    "llt_s": [0.0, 6553.5, 6553.54, 6553.55, -0.04, -0.05, math.inf, *_ODD],
    "energy_pct": _ENERGIES + _ODD,
    "il": _U8 + _ODD,
    "link_active": [True, False, 0, 2, None],
}
_CODE_EDGES = [63, 64, 255, 256, -1, 1.0, True, np.uint8(63), np.int64(64), None]


def _patch_variants() -> list[Any]:
    codes = list(range(25))
    out: list[Any] = [tuple(codes[:24]), (*codes, 0), codes, np.array(codes, dtype=np.uint8)]
    out.append(np.array(codes, dtype=np.int64))
    for k in (0, 12, 24):
        for v in _CODE_EDGES:
            out.append(tuple(v if j == k else c for j, c in enumerate(codes)))
    return out


def _edge_hellos(base: Hello) -> list[Hello]:
    """``base`` with one field (or one neighbour-entry field, or the patch) at each edge."""
    out = [replace(base, **{name: v}) for name, values in _FIELD_EDGES.items() for v in values]
    out += [replace(base, patch=p) for p in _patch_variants()]
    entry = NeighbourEntry(9, 12.3, 45.67, 8, True)
    for name, values in _ENTRY_EDGES.items():
        out += [replace(base, neighbours=(entry, replace(entry, **{name: v}))) for v in values]
    return out


@pytest.mark.parametrize("base", _BASES, ids=range(len(_BASES)))
def test_encode_fast_path_matches_reference_at_every_edge(base: Hello) -> None:
    for h in _edge_hellos(base):
        _check_encode_against_reference(h)


def _check_encode_against_reference(h: Hello) -> None:
    with warnings.catch_warnings(record=True) as reference_warnings:
        warnings.simplefilter("always")
        reference = outcome(h._encode_checked)
    with warnings.catch_warnings(record=True) as encode_warnings:
        warnings.simplefilter("always")
        assert outcome(h.encode) == reference, h
    # e.g. numpy's overflow warning for a float32 field: once, not once per path tried
    assert [str(w.message) for w in encode_warnings] == [
        str(w.message) for w in reference_warnings
    ], h
    try:
        fast = h._encode_fast()
    except Exception:
        fast = None
    if fast is not None:  # the fast path only ever returns the reference's bytes
        assert reference == ("ok", repr(fast)), h


@st.composite
def _nearly_valid_hellos(draw: st.DrawFn) -> Hello:
    """A valid Hello with one to three fields set to edge values."""
    h = draw(hellos)
    for name in draw(st.lists(st.sampled_from(sorted(_FIELD_EDGES)), min_size=1, max_size=3)):
        h = replace(h, **{name: draw(st.sampled_from(_FIELD_EDGES[name]))})
    return h


@settings(max_examples=500, deadline=None)
@given(_nearly_valid_hellos())
def test_encode_fast_path_matches_reference(h: Hello) -> None:
    _check_encode_against_reference(h)


@st.composite
def _patches(draw: st.DrawFn) -> Any:
    codes: list[Any] = draw(st.lists(st.integers(0, 63), min_size=25, max_size=25))
    for _ in range(draw(st.integers(0, 2))):
        codes[draw(st.integers(0, 24))] = draw(st.sampled_from(_CODE_EDGES))
    kind = draw(st.sampled_from(["tuple", "list", "short", "uint8", "int64", "float64"]))
    if kind in ("tuple", "list", "short"):
        return {"tuple": tuple(codes), "list": codes, "short": tuple(codes[:24])}[kind]
    try:
        return np.array(codes, dtype=kind)
    except (TypeError, ValueError, OverflowError):
        return tuple(codes)


@settings(max_examples=1000, deadline=None)
@given(_patches())
def test_patch_helpers_match_reference(codes: Any) -> None:
    assert outcome(lambda: pack_patch(codes)) == outcome(lambda: _pack_patch_checked(codes))

    def reference_array() -> Any:
        return np.array(codes, dtype=np.uint8).reshape(5, 5)

    def array_outcome(fn: Any) -> tuple[Any, ...]:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")  # numpy's cast warnings, say, must match too
            try:
                a = fn()
            except Exception as exc:
                return ("error", type(exc).__name__, str(exc), [str(w.message) for w in caught])
        flags = (a.flags.writeable, a.flags.c_contiguous)
        return ("ok", a.dtype, a.shape, a.tobytes(), flags, [str(w.message) for w in caught])

    h = replace(MINIMAL, patch=codes)
    assert array_outcome(h.patch_array) == array_outcome(reference_array)


@settings(max_examples=500, deadline=None)
@given(st.binary(min_size=0, max_size=22) | st.binary(min_size=19, max_size=19))
def test_unpack_patch_matches_reference(data: bytes) -> None:
    def reference() -> tuple[int, ...]:
        acc = int.from_bytes(data, "big")
        if acc & 0b11:
            raise WireFormatError("Hello.patch: padding bits not zero")
        acc >>= 2
        return tuple((acc >> (6 * (24 - k))) & 0x3F for k in range(25))

    assert outcome(lambda: unpack_patch(data)) == outcome(reference)


@pytest.mark.parametrize(
    "dtype", [np.uint8, np.int8, np.int64, np.uint64, np.float64, np.bool_, object]
)
def test_patch_from_array_matches_reference(dtype: Any) -> None:
    rng = np.random.default_rng(5)
    arr = rng.integers(0, 64, (5, 5)).astype(dtype)
    for a in (arr, arr.T, np.zeros_like(arr)):
        ref = tuple(int(v) for v in a.ravel())
        got = patch_from_array(a)
        assert got == ref and [type(v) for v in got] == [type(v) for v in ref]
