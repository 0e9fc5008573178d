"""Hello wire format: round trips, exact sizes, pinned vectors, errors and a fuzzed decoder."""

from __future__ import annotations

import math
import re
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uav_agent.mesh.hello import (
    Hello,
    MaskAnnouncement,
    NeighbourEntry,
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
)
# Worked field by field in docs/wire-format.md.
FULL_HEX = (
    "500101003d"  # header: magic, version 1, HELLO, body 61 bytes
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
    "01"  # one neighbour entry
    "000c"
    "01c8"
    "15ae"
    "02"
    "01"  # id 12, LLT 45.6 s, En 55.5 %, IL 2, link active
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
    "5001010035"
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
    "00"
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
    assert len(MINIMAL.encode()) == 58 == Hello.size_for(0) == MINIMAL.encoded_size
    assert len(FULL.encode()) == 66 == Hello.size_for(1)
    many = replace(FULL, neighbours=FULL.neighbours * 10)
    assert len(many.encode()) == 58 + 8 * 10 == many.encoded_size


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
    assert PacketHeader.decode(FULL.encode()).body_length == 61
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
        (corrupt(MINIMAL_HEX, 1, 2), "Header.version"),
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
        (corrupt(FULL_HEX, B + 60, 0x02), "Hello.neighbours[0].flags"),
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
    assert data[B + 48 : B + 53].hex() == "fffffffe00"
    data[B + 52] = 1  # the count byte, now at body offset 52
    with pytest.raises(WireFormatError, match=r"^Hello\.neighbours\[0\]\.node_id: truncated"):
        Hello.decode(bytes(data))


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
