"""Routing packets: round trips, exact sizes, pinned vectors, errors and fuzzed decoders."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any, Protocol

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uav_agent.mesh.packet_types import PacketType, WireFormatError, frame
from uav_agent.mesh.routing_packets import (
    DataHeader,
    LinkAck,
    NotifySource,
    PipeLink,
    PipeNode,
    Rerr,
    RouteSetup,
    Rrep,
    Rreq,
    Unreachable,
)


class Packet(Protocol):
    def encode(self) -> bytes: ...


RREQ = Rreq(7, 0x01020304, 0, 2, (3012.34, -1500.5), 9, 45.6, 87.65, (7, 12))
# The same RREQ from a Relay node: the circle it flies if it becomes a relay (version 3).
RREQ_CIRCLE = Rreq(
    7, 0x01020304, 0, 2, (3012.34, -1500.5), 9, 45.6, 87.65, (7, 12), ((2950.5, -1400.25), 103.6)
)
RREP = Rrep(7, 0x01020304, 0, 3, 11, 45.6, 55.5, (7, 12, 20, 0))
RERR = Rerr(12, (Unreachable(0, 5), Unreachable(7, 0x01020304)))
NOTIFY = NotifySource(
    0,
    7,
    123.456,
    (7, 12, 0),
    (PipeNode(7, 87.65, 2), PipeNode(12, 55.5, 4)),
    (PipeLink(7, 12, 45.6), PipeLink(12, 0, 300.0)),
)
DATA = DataHeader(1, 7, 0, 42, 1000.5, 1003.5, b"hi!")
ACK = LinkAck(12, 0x01020304)
SETUP = RouteSetup(7, 7, 0x01020304, (7, 12, 20, 0))

# Quoted in docs/wire-format.md, one per packet type.
VECTORS: list[tuple[Any, str]] = [
    (RREQ, "500302001c000701020304000002000498b2fffdb5de000901c8223d020007000c"),
    (
        RREQ_CIRCLE,
        "5003020026000701020304000002000498b2fffdb5de000901c8223d020007000c0004808afffddd07040c",
    ),
    (RREP, "5003030018000701020304000003000b01c815ae040007000c00140000"),
    (RERR, "500304000f000c02000000000005000701020304"),
    (
        NOTIFY,
        "5003050027000000070001e240030007000c0000020007223d02000c15ae04020007000c01c8000c00000bb8",
    ),
    (DATA, "50030600170001000700000000002a000f4434000f4fec0003686921"),
    (ACK, "5003070006000c01020304"),
    (SETUP, "50030900110007000701020304040007000c00140000"),
]
IDS = [type(p).__name__ + ("Circle" if p is RREQ_CIRCLE else "") for p, _ in VECTORS]


@pytest.mark.parametrize(("packet", "hex_"), VECTORS, ids=IDS)
def test_pinned_vectors(packet: Any, hex_: str) -> None:
    assert packet.encode().hex() == hex_
    assert type(packet).decode(bytes.fromhex(hex_)) == packet


def test_docs_quote_the_pinned_vectors() -> None:
    doc = (Path(__file__).parents[2] / "docs" / "wire-format.md").read_text(encoding="utf-8")
    blocks = {b.replace(" ", "").replace("\n", "") for b in re.findall(r"```\n(.*?)```", doc, re.S)}
    for _, hex_ in VECTORS:
        assert hex_ in blocks


@pytest.mark.parametrize(
    ("packet", "size"),
    [
        (RREQ, 5 + 24 + 2 * 2),
        (RREQ_CIRCLE, 5 + 24 + 2 * 2 + 10),
        (RREP, 5 + 16 + 2 * 4),
        (RERR, 5 + 3 + 6 * 2),
        (NOTIFY, 5 + 11 + 2 * 3 + 5 * 2 + 6 * 2),
        (DATA, 5 + 20 + 3),
        (ACK, 5 + 6),
        (SETUP, 5 + 9 + 2 * 4),
    ],
    ids=IDS,
)
def test_exact_sizes(packet: Packet, size: int) -> None:
    assert len(packet.encode()) == size


def test_empty_lists_round_trip() -> None:
    packets: list[Any] = [
        Rreq(1, 0, 0, 0, (0.0, 0.0), 0, 0.0, 0.0, ()),
        Rrep(1, 0, 0, 0, 0, 0.0, 100.0, ()),
        Rerr(1, ()),
        NotifySource(0, 1, 0.0, (), (), ()),
        DataHeader(0, 0, 0, 0, 0.0, 0.0, b""),
        RouteSetup(0, 0, 0, ()),
    ]
    sizes = [29, 21, 8, 16, 25, 14]
    for packet, size in zip(packets, sizes, strict=True):
        data = packet.encode()
        assert len(data) == size
        assert type(packet).decode(data) == packet


@pytest.mark.parametrize(("packet", "_hex"), VECTORS, ids=IDS)
def test_truncation_and_trailing_bytes_are_refused(packet: Any, _hex: str) -> None:
    data = packet.encode()
    body = data[5:]
    ptype = PacketType(data[2])
    name = type(packet).__name__
    circle = getattr(packet, "sender_circle", 0)
    for cut in range(len(body)):
        if circle is not None and cut == len(body) - 10 and name == "Rreq":
            continue  # the same RREQ without its optional circle: valid
        with pytest.raises(WireFormatError, match=rf"^{name}\.\w+: truncated"):
            type(packet).decode(frame(ptype, body[:cut]))
    # A plain RREQ's next bytes would be its optional circle (10): what follows is trailing.
    extra = b"\x00" * 9 + b"\x01" + b"\x00" if circle is None else b"\x00"
    with pytest.raises(WireFormatError, match=rf"^{name}\.end: 1 unexpected trailing bytes"):
        type(packet).decode(frame(ptype, body + extra))
    with pytest.raises(WireFormatError, match=r"^Header\.body_length"):
        type(packet).decode(data[:-1])


def test_truncation_names_the_field() -> None:
    body = RREQ.encode()[5:]
    with pytest.raises(WireFormatError, match=r"^Rreq\.rreq_id: truncated"):
        Rreq.decode(frame(PacketType.RREQ, body[:4]))
    with pytest.raises(WireFormatError, match=r"^Rreq\.path: truncated"):
        Rreq.decode(frame(PacketType.RREQ, body[:-1]))
    cbody = RREQ_CIRCLE.encode()[5:]
    for cut in (1, 9):
        with pytest.raises(WireFormatError, match=r"^Rreq\.sender_circle: truncated"):
            Rreq.decode(frame(PacketType.RREQ, cbody[:-cut]))
    zero_radius = cbody[:-2] + b"\x00\x00"
    with pytest.raises(WireFormatError, match=r"^Rreq\.sender_circle: radius 0"):
        Rreq.decode(frame(PacketType.RREQ, zero_radius))
    nbody = NOTIFY.encode()[5:]
    with pytest.raises(WireFormatError, match=r"^NotifySource\.links: truncated"):
        NotifySource.decode(frame(PacketType.NOTIFY_SOURCE, nbody[:-2]))


def test_route_setup_layout() -> None:
    data = SETUP.encode()
    assert data[:5].hex() == "5003090011"  # ROUTE_SETUP, body 9 + 2 * 4 = 17 bytes
    body = data[5:]
    assert body[0:2].hex() == "0007"  # flow id
    assert body[2:4].hex() == "0007"  # source id
    assert body[4:8].hex() == "01020304"  # setup id
    assert body[8] == 4  # route length, then the ids
    assert body[9:].hex() == "0007000c00140000"


def test_route_setup_truncation_names_the_field() -> None:
    body = SETUP.encode()[5:]
    for cut, field in [(1, "flow_id"), (3, "source_id"), (7, "setup_id"), (8, "route")]:
        with pytest.raises(WireFormatError, match=rf"^RouteSetup\.{field}: truncated"):
            RouteSetup.decode(frame(PacketType.ROUTE_SETUP, body[:cut]))
    longer = bytearray(body)
    longer[8] = 5  # claims five ids, four follow
    with pytest.raises(WireFormatError, match=r"^RouteSetup\.route: truncated"):
        RouteSetup.decode(frame(PacketType.ROUTE_SETUP, bytes(longer)))
    longer[8] = 3  # claims three ids, four follow
    with pytest.raises(WireFormatError, match=r"^RouteSetup\.end: 2 unexpected trailing"):
        RouteSetup.decode(frame(PacketType.ROUTE_SETUP, bytes(longer)))


def test_route_setup_with_the_longest_route_round_trips() -> None:
    setup = RouteSetup(1, 1, 0xFFFFFFFF, tuple(range(255)))
    data = setup.encode()
    assert len(data) == 5 + 9 + 2 * 255
    assert RouteSetup.decode(data) == setup


def test_data_payload_length_is_checked() -> None:
    body = bytearray(DATA.encode()[5:])
    body[19] = 4  # claims 4 payload bytes, 3 follow
    with pytest.raises(WireFormatError, match=r"^DataHeader\.payload: truncated"):
        DataHeader.decode(frame(PacketType.DATA, bytes(body)))
    body[19] = 2  # claims 2, 3 follow
    with pytest.raises(WireFormatError, match=r"^DataHeader\.end: 1 unexpected trailing"):
        DataHeader.decode(frame(PacketType.DATA, bytes(body)))


def test_energy_above_100_percent_is_refused() -> None:
    body = bytearray(RREP.encode()[5:])
    body[13:15] = (10001).to_bytes(2, "big")
    with pytest.raises(WireFormatError, match=r"^Rrep\.en_r: 10001 exceeds"):
        Rrep.decode(frame(PacketType.RREP, bytes(body)))
    with pytest.raises(WireFormatError, match=r"^Rreq\.en_r: 100.01 % out of range"):
        Rreq(1, 0, 0, 0, (0.0, 0.0), 0, 0.0, 100.01, ()).encode()


def test_notify_node_energy_above_100_percent_is_refused() -> None:
    packet = NotifySource(0, 1, 0.0, (1,), (PipeNode(4, 50.0, 2), PipeNode(5, 60.0, 1)), ())
    body = bytearray(packet.encode()[5:])
    second_energy = 8 + 1 + 2 + 1 + 5 + 2  # fixed part, route, count, first node, id
    assert body[second_energy : second_energy + 2] == (6000).to_bytes(2, "big")
    body[second_energy : second_energy + 2] = (10001).to_bytes(2, "big")
    with pytest.raises(WireFormatError, match=r"^NotifySource\.nodes: 10001 exceeds"):
        NotifySource.decode(frame(PacketType.NOTIFY_SOURCE, bytes(body)))


def test_wrong_type_is_refused() -> None:
    with pytest.raises(WireFormatError, match=r"^RREP: header type is RREQ"):
        Rrep.decode(RREQ.encode())


@pytest.mark.parametrize(
    ("packet", "message"),
    [
        (Rreq(1, 0, 0, 0, (0.0, 0.0), 0, 6553.6, 0.0, ()), r"^Rreq\.rlt_r: 65536 out of range"),
        (Rreq(1, 0, 0, 256, (0.0, 0.0), 0, 0.0, 0.0, ()), r"^Rreq\.hop_count: 256 out of"),
        (Rreq(1, 0, 0, 0, (float("nan"), 0.0), 0, 0.0, 0.0, ()), r"^Rreq\.sender_position"),
        (
            Rreq(1, 0, 0, 0, (0.0, 0.0), 0, 0.0, 0.0, (), ((0.0, 0.0), 0.04)),
            r"^Rreq\.sender_circle: radius 0.04 m must be > 0",
        ),
        (
            Rreq(1, 0, 0, 0, (0.0, 0.0), 0, 0.0, 0.0, (), ((0.0, 0.0), 6553.6)),
            r"^Rreq\.sender_circle: 65536 out of range",
        ),
        (Rrep(1, 0, 0, 0, 0, 0.0, 0.0, tuple(range(256))), r"^Rrep\.route: 256 ids"),
        (Rrep(1, 1 << 32, 0, 0, 0, 0.0, 0.0, ()), r"^Rrep\.rreq_id: 4294967296 out of"),
        (Rerr(1, (Unreachable(70000, 0),)), r"^Rerr\.unreachable: 70000 out of"),
        (NotifySource(0, 1, -0.001, (), (), ()), r"^NotifySource\.send_time: -1 out of"),
        (NotifySource(0, 1, 0.0, (), (PipeNode(1, 50.0, 256),), ()), r"^NotifySource\.nodes"),
        # The lists are packed at once; a bad value is still named as one-by-one writing did.
        (
            NotifySource(0, 1, 0.0, (), (PipeNode(1, 50.0, 2), PipeNode(70000, 1.0, 0)), ()),
            r"^NotifySource\.nodes: 70000 out of range 0\.\.65535$",
        ),
        (
            NotifySource(0, 1, 0.0, (), (PipeNode(1, 100.5, 2),), ()),
            r"^NotifySource\.nodes: 100\.5 % out of range 0\.\.100$",
        ),
        (
            NotifySource(0, 1, 0.0, (), (), (PipeLink(1, 2, 3.0), PipeLink(1, 2, 6553.6))),
            r"^NotifySource\.links: 65536 out of range 0\.\.65535$",
        ),
        (
            NotifySource(0, 1, 0.0, (), (), (PipeLink(1, -2, 3.0),)),
            r"^NotifySource\.links: -2 out of range 0\.\.65535$",
        ),
        (
            NotifySource(0, 1, 0.0, (1, 2.5), (), ()),  # type: ignore[arg-type]
            r"^NotifySource\.route: 2\.5 is not an integer$",
        ),
        (DataHeader(0, 0, 0, 0, 0.0, 0.0, bytes(65516)), r"^Header\.body_length"),
        (LinkAck(-1, 0), r"^LinkAck\.acker_id: -1 out of"),
        (RouteSetup(70000, 0, 0, ()), r"^RouteSetup\.flow_id: 70000 out of"),
        (RouteSetup(0, 0, -1, ()), r"^RouteSetup\.setup_id: -1 out of"),
        (RouteSetup(0, 0, 0, tuple(range(256))), r"^RouteSetup\.route: 256 ids"),
        (RouteSetup(0, 0, 0, (1, 65536)), r"^RouteSetup\.route: 65536 out of"),
    ],
)
def test_unencodable_values_are_refused(packet: Packet, message: str) -> None:
    with pytest.raises(WireFormatError, match=message):
        packet.encode()


# Hypothesis: valid values round trip; random or mutated bytes only raise WireFormatError.

_ID = st.integers(0, 0xFFFF)
_U32 = st.integers(0, 0xFFFFFFFF)
_IDS = st.lists(_ID, max_size=20).map(tuple)
_DECIS = st.integers(0, 0xFFFF).map(lambda v: v / 10.0)
_ENERGY = st.integers(0, 10000).map(lambda v: v / 100.0)
_MS = _U32.map(lambda v: v / 1000.0)
_CM = st.integers(-(2**31), 2**31 - 1).map(lambda v: v / 100.0)

PACKETS: st.SearchStrategy[Any] = st.one_of(
    st.builds(
        Rreq, _ID, _U32, _ID, st.integers(0, 255), st.tuples(_CM, _CM), _ID, _DECIS, _ENERGY, _IDS
    ),
    st.builds(Rrep, _ID, _U32, _ID, st.integers(0, 255), _ID, _DECIS, _ENERGY, _IDS),
    st.builds(Rerr, _ID, st.lists(st.builds(Unreachable, _ID, _U32), max_size=10).map(tuple)),
    st.builds(
        NotifySource,
        _ID,
        _ID,
        _MS,
        _IDS,
        st.lists(st.builds(PipeNode, _ID, _ENERGY, st.integers(0, 255)), max_size=10).map(tuple),
        st.lists(st.builds(PipeLink, _ID, _ID, _DECIS), max_size=10).map(tuple),
    ),
    st.builds(DataHeader, _ID, _ID, _ID, _U32, _MS, _MS, st.binary(max_size=64)),
    st.builds(LinkAck, _ID, _U32),
    st.builds(RouteSetup, _ID, _ID, _U32, _IDS),
)

DECODERS: dict[PacketType, Any] = {
    PacketType.RREQ: Rreq,
    PacketType.RREP: Rrep,
    PacketType.RERR: Rerr,
    PacketType.NOTIFY_SOURCE: NotifySource,
    PacketType.DATA: DataHeader,
    PacketType.ACK: LinkAck,
    PacketType.ROUTE_SETUP: RouteSetup,
}


def _decode_or_refuse(cls: Any, data: bytes) -> None:
    try:
        packet = cls.decode(data)
    except WireFormatError as exc:
        assert "\n" not in str(exc)
        return
    assert packet.encode() == data


@settings(max_examples=300)
@given(PACKETS)
def test_valid_values_round_trip(packet: Any) -> None:
    data = packet.encode()
    assert type(packet).decode(data) == packet
    assert type(packet).decode(data).encode() == data


@settings(max_examples=300)
@given(st.sampled_from(sorted(DECODERS)), st.binary(max_size=80))
def test_fuzz_random_bodies(ptype: PacketType, body: bytes) -> None:
    _decode_or_refuse(DECODERS[ptype], frame(ptype, body))


@settings(max_examples=200)
@given(st.sampled_from(sorted(DECODERS)), st.binary(max_size=40))
def test_fuzz_random_bytes(ptype: PacketType, data: bytes) -> None:
    _decode_or_refuse(DECODERS[ptype], data)


@settings(max_examples=300)
@given(PACKETS, st.data())
def test_fuzz_mutated_packets(packet: Any, data: st.DataObject) -> None:
    raw = bytearray(packet.encode())
    i = data.draw(st.integers(0, len(raw) - 1))
    raw[i] = data.draw(st.integers(0, 255))
    if data.draw(st.booleans()):
        raw = raw[: data.draw(st.integers(0, len(raw)))]
    _decode_or_refuse(type(packet), bytes(raw))
