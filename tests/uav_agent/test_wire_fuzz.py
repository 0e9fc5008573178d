"""Every mesh decoder against random and mutated bytes, and every vector in the docs.

Whatever the input, a decoder either raises WireFormatError (one line) or returns a packet
that re-encodes to exactly the input bytes (canonical encoding). Nothing else escapes.
"""

from __future__ import annotations

import re
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uav_agent.mesh.data_burst import DataBurstPacket
from uav_agent.mesh.hello import Hello, MaskAnnouncement, NeighbourEntry
from uav_agent.mesh.packet_types import HEADER_SIZE, PacketType, WireFormatError, frame, peek_type
from uav_agent.mesh.pheromone_map import PheromoneMapShare, WidePheromoneMapShare
from uav_agent.mesh.planned_points import PlannedPoint, PlannedPointsShare
from uav_agent.mesh.routing_packets import (
    CONTROL_DECODERS,
    DataHeader,
    LinkAck,
    NotifySource,
    PipeLink,
    PipeNode,
    Rerr,
    RouteSetup,
    Rrep,
    Rreq,
)
from uav_agent.mobility.mask import MaskOrientation

DECODERS: dict[PacketType, Any] = {
    PacketType.HELLO: Hello,
    PacketType.PHEROMONE_MAP: PheromoneMapShare,
    PacketType.PHEROMONE_MAP_WIDE: WidePheromoneMapShare,
    **CONTROL_DECODERS,
    PacketType.DATA: DataHeader,
    PacketType.ACK: LinkAck,
    PacketType.DATA_BURST: DataBurstPacket,
    PacketType.PLANNED_POINTS: PlannedPointsShare,
}
TYPES = sorted(DECODERS)
TYPE_IDS = [t.name for t in TYPES]

DOC = Path(__file__).parents[2] / "docs" / "wire-format.md"


def doc_vectors() -> list[bytes]:
    """Every fenced block of hex on the wire-format page (a space may split header/body)."""
    text = DOC.read_text(encoding="utf-8")
    blocks = re.findall(r"^```\n([0-9a-f][0-9a-f ]*)\n```$", text, flags=re.MULTILINE)
    return [bytes.fromhex(b.replace(" ", "")) for b in blocks]


# Valid packets to mutate: the documented vectors plus a few more of each type.
_rng = np.random.default_rng(3)
_EXTRA: list[Any] = [
    Hello(
        node_id=0xFFFF,
        send_time_s=4294967.295,
        position=(-21474836.48, 21474836.47),
        velocity=(-327.68, 327.67),
        patch_centre_cell=(254, 0),
        patch=(63,) * 25,
        hop_count=254,
        energy_pct=0.0,
        il=255,
        next_waypoint_cell=(1, 2),
        mask=MaskAnnouncement((3, 4), MaskOrientation.EAST_WEST),
        neighbours=(
            NeighbourEntry(1, 0.0, 0.0, 0, False),
            NeighbourEntry(2, 6553.5, 100.0, 255, True),
        ),
        monitoring_target=True,
        bs_seq=0xFFFFFFFF,
    ),
    PheromoneMapShare(1, 0.0, np.array([[63]], dtype=np.uint8)),
    PheromoneMapShare(2, 2.0, _rng.integers(0, 64, (7, 5)).astype(np.uint8)),
    Rreq(1, 0, 0, 0, (0.0, 0.0), 0, 0.0, 0.0, ()),
    Rrep(1, 0xFFFFFFFF, 0, 255, 0xFFFF, 6553.5, 100.0, (1, 2)),
    Rerr(1, ()),
    NotifySource(0, 1, 0.0, (), (PipeNode(1, 0.0, 0),), (PipeLink(0, 1, 0.1),)),
    RouteSetup(0, 0, 0, ()),
    RouteSetup(3, 3, 9, (3, 5, 0)),
    DataHeader(0, 0, 0, 0, 0.0, 0.0, b""),
    LinkAck(0xFFFF, 0xFFFFFFFF),
    DataBurstPacket(0, 0, 0, 0, 0, 1, 0.0, 0.0, 0.001, 0, 1),
    DataBurstPacket(1, 2, 3, 4, 0xFFFFFFFF, 1, 4294967.295, 4294.967295, 65.535, 255, 0xFFFF),
    PlannedPointsShare(0xFFFF, (PlannedPoint(0, (0, 0), 0), PlannedPoint(0xFFFF, (254, 254), 255))),
]


def _seeds() -> dict[PacketType, list[bytes]]:
    seeds: dict[PacketType, list[bytes]] = defaultdict(list)
    for data in doc_vectors() + [p.encode() for p in _EXTRA]:
        seeds[peek_type(data)].append(data)
    return seeds


SEEDS = _seeds()


def check(cls: Any, data: bytes) -> None:
    """Decode ``data`` as bytes, bytearray and memoryview: refused alike, or canonical."""
    outcomes = []
    for buf in (data, bytearray(data), memoryview(data)):
        try:
            packet = cls.decode(buf)
        except WireFormatError as exc:
            message = str(exc)
            assert message and "\n" not in message
            outcomes.append(("error", message))
            continue
        assert packet.encode() == data
        outcomes.append(("ok", packet.encode()))
    assert outcomes[0] == outcomes[1] == outcomes[2]


_BYTE = st.sampled_from([0, 1, 2, 0x7F, 0x80, 0xFE, 0xFF]) | st.integers(0, 255)


@st.composite
def mutations(draw: st.DrawFn, seeds: list[bytes]) -> bytes:
    """A valid packet with a few bytes set, flipped, inserted or deleted, or cut short;
    usually with the header's body length then fixed, so the body checks get exercised."""
    data = bytearray(draw(st.sampled_from(seeds)))
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["set", "set", "flip", "insert", "delete", "truncate"]))
        if op == "insert":
            data.insert(draw(st.integers(0, len(data))), draw(_BYTE))
            continue
        if not data:
            continue
        # Mostly in the body: the header's checks are few and simple.
        lo = HEADER_SIZE if len(data) > HEADER_SIZE and draw(st.integers(0, 4)) else 0
        i = draw(st.integers(lo, len(data) - 1))
        if op == "set":
            data[i] = draw(_BYTE)
        elif op == "flip":
            data[i] ^= 1 << draw(st.integers(0, 7))
        elif op == "delete":
            del data[i]
        else:
            del data[i:]
    if len(data) >= HEADER_SIZE and draw(st.integers(0, 3)):
        data[3:5] = (len(data) - HEADER_SIZE).to_bytes(2, "big")
    return bytes(data)


@pytest.mark.parametrize("ptype", TYPES, ids=TYPE_IDS)
@settings(max_examples=200, deadline=None)
@given(data=st.binary(max_size=80))
def test_random_bytes(ptype: PacketType, data: bytes) -> None:
    check(DECODERS[ptype], data)


@pytest.mark.parametrize("ptype", TYPES, ids=TYPE_IDS)
@settings(max_examples=200, deadline=None)
@given(body=st.binary(max_size=120))
def test_random_bodies_behind_a_valid_header(ptype: PacketType, body: bytes) -> None:
    check(DECODERS[ptype], frame(ptype, body))


@pytest.mark.parametrize("ptype", TYPES, ids=TYPE_IDS)
@settings(max_examples=200, deadline=None)
@given(st.data())
def test_mutated_valid_packets(ptype: PacketType, data: st.DataObject) -> None:
    check(DECODERS[ptype], data.draw(mutations(SEEDS[ptype])))


def test_every_packet_type_has_a_decoder_and_seeds() -> None:
    assert set(DECODERS) == set(PacketType)
    for ptype in PacketType:
        assert len(SEEDS[ptype]) >= 2, ptype.name


def test_every_packet_type_has_a_documented_section_and_vector() -> None:
    text = DOC.read_text(encoding="utf-8")
    documented = {peek_type(v) for v in doc_vectors()}
    for ptype in PacketType:
        assert re.search(rf"^#+ .*\(type {int(ptype)}\)", text, flags=re.MULTILINE), ptype.name
        assert ptype in documented, ptype.name
        assert f"| {int(ptype)} " in text and f"`{ptype.name}`" in text, ptype.name


@pytest.mark.parametrize("data", doc_vectors(), ids=lambda d: d[:5].hex())
def test_documented_vectors_decode_canonically(data: bytes) -> None:
    cls = DECODERS[peek_type(data)]
    packet = cls.decode(data)
    assert packet.encode() == data


@pytest.mark.parametrize("ptype", TYPES, ids=TYPE_IDS)
def test_decoders_refuse_every_other_type(ptype: PacketType) -> None:
    for other, seeds in SEEDS.items():
        if other == ptype:
            continue
        with pytest.raises(WireFormatError, match=rf"^{ptype.name}: header type is {other.name}"):
            DECODERS[ptype].decode(seeds[0])
