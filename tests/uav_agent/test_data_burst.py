"""DataBurst packet: pinned vector, exact size, round trips, quantisation and errors."""

from __future__ import annotations

import math
import re
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uav_agent.mesh.data_burst import BODY_SIZE, PACKET_SIZE, DataBurstPacket
from uav_agent.mesh.packet_types import PacketType, WireFormatError, frame
from uav_agent.mesh.routing_packets import LinkAck
from uav_agent.radio.burst import DataBurst

# 30 packets of a 3.5 Mbit/s flow of 1500-byte packets (one every 3428.57 us, sent as
# 3429 us), forwarded by node 12 to node 20 after one hop.
BURST = DataBurst(7, 1000, 30, 1000.5, 1500 * 8 / 3.5e6, 3.0, 1)
PACKET = DataBurstPacket.from_burst(BURST, 12, 20, 0x01020304, 1500)
# Worked field by field in docs/wire-format.md.
PACKET_HEX = (
    "50030a001d"  # header: magic, version 3, DATA_BURST (10), body 29 bytes
    "000c"  # sender 12
    "0014"  # next hop 20
    "01020304"  # frame seq
    "0007"  # flow 7
    "000003e8"  # first seq 1000
    "001e"  # count 30
    "000f4434"  # gen time 1000500 ms
    "00000d65"  # interval 3429 us
    "0bb8"  # TTL 3000 ms
    "01"  # hops 1
    "05dc"  # payload bytes 1500
)

# Body offset and name of every field, in order.
FIELDS = [
    (0, "sender_id"),
    (2, "next_hop_id"),
    (4, "frame_seq"),
    (8, "flow_id"),
    (10, "first_seq"),
    (14, "count"),
    (16, "gen_time"),
    (20, "interval"),
    (24, "ttl"),
    (26, "hops"),
    (27, "payload_bytes"),
]


def _decode_body(body: bytes) -> DataBurstPacket:
    return DataBurstPacket.decode(frame(PacketType.DATA_BURST, body))


def _with_field(data: bytes, offset: int, size: int, value: int) -> bytes:
    """``data`` (a whole packet) with the body field at ``offset`` set to ``value``."""
    raw = bytearray(data)
    raw[5 + offset : 5 + offset + size] = value.to_bytes(size, "big")
    return bytes(raw)


# --- vector, size, layout ---------------------------------------------------------------


def test_pinned_vector() -> None:
    expected = DataBurstPacket(12, 20, 0x01020304, 7, 1000, 30, 1000.5, 0.003429, 3.0, 1, 1500)
    assert expected == PACKET
    assert PACKET.encode().hex() == PACKET_HEX
    assert DataBurstPacket.decode(bytes.fromhex(PACKET_HEX)) == PACKET


def test_docs_quote_the_pinned_vector() -> None:
    doc = (Path(__file__).parents[2] / "docs" / "wire-format.md").read_text(encoding="utf-8")
    blocks = [b.replace(" ", "").strip() for b in re.findall(r"```\n(.*?)```", doc, re.S)]
    assert PACKET_HEX in blocks


def test_exact_size() -> None:
    assert BODY_SIZE == 29 and PACKET_SIZE == 34
    smallest = DataBurstPacket(0, 0, 0, 0, 0, 1, 0.0, 0.0, 0.001, 0, 1)
    largest = DataBurstPacket(
        0xFFFF, 0xFFFF, 0xFFFFFFFF, 0xFFFF, 0, 0xFFFF, 4294967.295, 4294.967295, 65.535, 255, 0xFFFF
    )
    for packet in (PACKET, smallest, largest):
        data = packet.encode()
        assert len(data) == PACKET_SIZE
        assert data[3:5] == BODY_SIZE.to_bytes(2, "big")
        assert DataBurstPacket.decode(data) == packet


def test_every_field_sits_at_its_offset() -> None:
    """Setting each field to a distinct value changes exactly its documented bytes."""
    sizes = [b - a for (a, _), (b, _) in zip(FIELDS, [*FIELDS[1:], (BODY_SIZE, "")], strict=True)]
    assert sizes == [2, 2, 4, 2, 4, 2, 4, 4, 2, 1, 2]
    base = DataBurstPacket(0, 0, 0, 0, 0, 1, 0.0, 0.0, 0.001, 0, 1)
    changes: dict[str, Any] = {
        "sender_id": 0xA1B2,
        "next_hop_id": 0xC3D4,
        "frame_seq": 0x01020304,
        "flow_id": 0xE5F6,
        "first_seq": 0x0A0B0C0D,
        "count": 0x1234,
        "gen_time_s": 0x05060708 / 1000,
        "interval_s": 0x090A0B0C / 1e6,
        "ttl_s": 0x0D0E / 1000,
        "hops": 0x7F,
        "payload_bytes": 0x4321,
    }
    wire = [0xA1B2, 0xC3D4, 0x01020304, 0xE5F6, 0x0A0B0C0D, 0x1234]
    wire += [0x05060708, 0x090A0B0C, 0x0D0E, 0x7F, 0x4321]
    zero = base.encode()
    for (offset, field), size, (attr, value), raw in zip(
        FIELDS, sizes, changes.items(), wire, strict=True
    ):
        assert attr.removesuffix("_s") == field
        data = replace(base, **{attr: value}).encode()
        assert data == _with_field(zero, offset, size, raw), field


# --- round trips ------------------------------------------------------------------------

_U16 = st.integers(0, 0xFFFF)
_U32 = st.integers(0, 0xFFFFFFFF)


@st.composite
def packets(draw: st.DrawFn) -> DataBurstPacket:
    """Valid packets with quantised times."""
    first_seq = draw(_U32)
    count = draw(st.integers(1, min(0xFFFF, 0xFFFFFFFF - first_seq + 1)))
    return DataBurstPacket(
        sender_id=draw(_U16),
        next_hop_id=draw(_U16),
        frame_seq=draw(_U32),
        flow_id=draw(_U16),
        first_seq=first_seq,
        count=count,
        gen_time_s=draw(_U32) / 1000,
        interval_s=draw(_U32) / 1e6,
        ttl_s=draw(st.integers(1, 0xFFFF)) / 1000,
        hops=draw(st.integers(0, 255)),
        payload_bytes=draw(st.integers(1, 0xFFFF)),
    )


@settings(max_examples=300, deadline=None)
@given(packets())
def test_round_trip(packet: DataBurstPacket) -> None:
    data = packet.encode()
    assert len(data) == PACKET_SIZE
    back = DataBurstPacket.decode(data)
    assert back == packet
    assert back.encode() == data
    assert DataBurstPacket.decode(bytearray(data)) == packet
    assert DataBurstPacket.decode(memoryview(data)) == packet


@settings(max_examples=300, deadline=None)
@given(packets())
def test_to_burst_then_from_burst_is_the_identity(packet: DataBurstPacket) -> None:
    burst = packet.to_burst()
    assert (burst.flow_id, burst.first_seq, burst.count, burst.hops) == (
        packet.flow_id,
        packet.first_seq,
        packet.count,
        packet.hops,
    )
    again = DataBurstPacket.from_burst(
        burst, packet.sender_id, packet.next_hop_id, packet.frame_seq, packet.payload_bytes
    )
    assert again == packet


def test_from_burst_and_back_keeps_a_quantised_burst() -> None:
    burst = DataBurst(3, 17, 5, 12.345, 0.004, 3.0, 2)
    packet = DataBurstPacket.from_burst(burst, 3, 9, 77, 1500)
    assert (packet.sender_id, packet.next_hop_id, packet.frame_seq) == (3, 9, 77)
    assert packet.payload_bytes == 1500
    assert packet.to_burst() == burst
    assert DataBurstPacket.decode(packet.encode()).to_burst() == burst


@settings(max_examples=300, deadline=None)
@given(
    first_seq=st.integers(0, 2**32 - 2**16),
    count=st.integers(1, 0xFFFF),
    gen_time_s=st.floats(0, 4e6),
    interval_s=st.floats(0, 1.0),
    ttl_s=st.floats(0.001, 65.5),
    hops=st.integers(0, 255),
)
def test_from_burst_quantises_within_half_a_step(
    first_seq: int, count: int, gen_time_s: float, interval_s: float, ttl_s: float, hops: int
) -> None:
    burst = DataBurst(7, first_seq, count, gen_time_s, interval_s, ttl_s, hops)
    packet = DataBurstPacket.from_burst(burst, 1, 2, 3, 1500)
    assert DataBurstPacket.decode(packet.encode()) == packet  # quantised: a fixed point
    back = packet.to_burst()
    assert (back.flow_id, back.first_seq, back.count, back.hops) == (7, first_seq, count, hops)
    eps = 1e-8  # float rounding of the SI values themselves (times below 5e6 s)
    assert abs(back.gen_time_s - gen_time_s) <= 0.0005 + eps
    assert abs(back.interval_s - interval_s) <= 0.0000005 + eps
    assert abs(back.ttl_s - ttl_s) <= 0.0005 + eps
    # The documented bound for the last (worst) packet k of the burst.
    k = count - 1
    error = (back.gen_time_s + k * back.interval_s) - (gen_time_s + k * interval_s)
    assert abs(error) <= 0.0005 + k * 0.0000005 + eps


def test_from_burst_after_split_and_hop() -> None:
    head, tail = BURST.split(10)
    assert head is not None and tail is not None
    for part in (head, tail, tail.hopped()):
        packet = DataBurstPacket.from_burst(part, 12, 20, 5, 1500)
        back = DataBurstPacket.decode(packet.encode()).to_burst()
        assert (back.first_seq, back.count, back.hops) == (part.first_seq, part.count, part.hops)
        assert back.gen_time_s == pytest.approx(part.gen_time_s, abs=0.0005)
    assert DataBurstPacket.from_burst(tail, 1, 2, 3, 4).first_seq == 1010
    assert DataBurstPacket.from_burst(tail.hopped(), 1, 2, 3, 4).hops == 2


def test_link_ack_quotes_the_frame_seq() -> None:
    ack = LinkAck(PACKET.next_hop_id, PACKET.frame_seq)
    assert LinkAck.decode(ack.encode()).frame_seq == 0x01020304
    assert ack.encode()[7:].hex() == PACKET_HEX[18:26]  # the same four bytes


def test_numpy_integers_are_accepted() -> None:
    packet = DataBurstPacket(
        np.uint16(12),  # type: ignore[arg-type]
        np.int64(20),  # type: ignore[arg-type]
        np.uint32(0x01020304),  # type: ignore[arg-type]
        np.int32(7),  # type: ignore[arg-type]
        np.uint32(1000),  # type: ignore[arg-type]
        np.uint16(30),  # type: ignore[arg-type]
        np.float64(1000.5),
        np.float32(0.003429),  # type: ignore[arg-type]
        3.0,
        np.uint8(1),  # type: ignore[arg-type]
        np.int16(1500),  # type: ignore[arg-type]
    )
    assert packet.encode().hex() == PACKET_HEX


# --- decoding errors --------------------------------------------------------------------


def test_truncation_names_the_field() -> None:
    body = PACKET.encode()[5:]
    for cut in range(BODY_SIZE):
        field = [name for offset, name in FIELDS if offset <= cut][-1]  # the one cut short
        with pytest.raises(WireFormatError, match=rf"^DataBurstPacket\.{field}: truncated"):
            _decode_body(body[:cut])


def test_trailing_bytes_are_refused() -> None:
    body = PACKET.encode()[5:]
    with pytest.raises(WireFormatError, match=r"^DataBurstPacket\.end: 1 unexpected trailing"):
        _decode_body(body + b"\x00")
    with pytest.raises(WireFormatError, match=r"^DataBurstPacket\.end: 29 unexpected trailing"):
        _decode_body(body + body)


def test_header_problems_are_refused() -> None:
    data = PACKET.encode()
    with pytest.raises(WireFormatError, match=r"^Header\.body_length: 29 but 28"):
        DataBurstPacket.decode(data[:-1])
    with pytest.raises(WireFormatError, match=r"^Header\.body_length: 29 but 30"):
        DataBurstPacket.decode(data + b"\x00")
    with pytest.raises(WireFormatError, match=r"^DATA_BURST: header type is ACK"):
        DataBurstPacket.decode(LinkAck(1, 2).encode())
    with pytest.raises(WireFormatError, match=r"^Header\.version: 1 not supported"):
        DataBurstPacket.decode(data[:1] + b"\x01" + data[2:])
    with pytest.raises(WireFormatError, match=r"^Header\.magic"):
        DataBurstPacket.decode(b"\x00" + data[1:])
    with pytest.raises(WireFormatError, match=r"^Header: 0 bytes"):
        DataBurstPacket.decode(b"")


@pytest.mark.parametrize(
    ("offset", "size", "value", "message"),
    [
        (14, 2, 0, r"^DataBurstPacket\.count: 0, must be at least 1$"),
        (24, 2, 0, r"^DataBurstPacket\.ttl: 0 ms, must be at least 1$"),
        (27, 2, 0, r"^DataBurstPacket\.payload_bytes: 0, must be at least 1$"),
        (10, 4, 0xFFFFFFFF - 28, r"^DataBurstPacket\.count: last seq 4294967267 \+ 30 - 1 "),
    ],
)
def test_bad_values_are_refused(offset: int, size: int, value: int, message: str) -> None:
    data = _with_field(PACKET.encode(), offset, size, value)
    with pytest.raises(WireFormatError, match=message):
        DataBurstPacket.decode(data)


def test_the_last_seq_may_be_the_largest_u32() -> None:
    data = _with_field(PACKET.encode(), 10, 4, 0xFFFFFFFF - 29)  # seqs ..., 2**32 - 1
    packet = DataBurstPacket.decode(data)
    assert packet.first_seq + packet.count - 1 == 0xFFFFFFFF
    assert packet.encode() == data


def test_zero_interval_and_extremes_decode() -> None:
    data = _with_field(PACKET.encode(), 20, 4, 0)
    assert DataBurstPacket.decode(data).interval_s == 0.0
    assert DataBurstPacket.decode(data).to_burst().last_gen_time_s == 1000.5
    for offset, size, _value in [(16, 4, 0), (20, 4, 0), (24, 2, 0), (26, 1, 0)]:
        data = _with_field(PACKET.encode(), offset, size, (1 << (8 * size)) - 1)
        assert DataBurstPacket.decode(data).encode() == data


# --- encoding errors --------------------------------------------------------------------


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"sender_id": 0x10000}, r"^DataBurstPacket\.sender_id: 65536 out of range"),
        ({"next_hop_id": -1}, r"^DataBurstPacket\.next_hop_id: -1 out of range"),
        ({"frame_seq": 2**32}, r"^DataBurstPacket\.frame_seq: 4294967296 out of range"),
        ({"flow_id": 1.0}, r"^DataBurstPacket\.flow_id: 1.0 is not an integer"),
        ({"first_seq": -1}, r"^DataBurstPacket\.first_seq: -1 out of range"),
        ({"count": 0}, r"^DataBurstPacket\.count: 0, must be at least 1$"),
        ({"count": 0x10000}, r"^DataBurstPacket\.count: 65536 out of range"),
        ({"first_seq": 0xFFFFFFFF}, r"^DataBurstPacket\.count: last seq 4294967295 \+ 30"),
        ({"gen_time_s": -0.001}, r"^DataBurstPacket\.gen_time: -1 out of range"),
        ({"gen_time_s": 4294967.2955}, r"^DataBurstPacket\.gen_time: 4294967296 out of"),
        ({"gen_time_s": math.nan}, r"^DataBurstPacket\.gen_time: nan is not finite"),
        ({"interval_s": -1e-6}, r"^DataBurstPacket\.interval: -1 out of range"),
        ({"interval_s": math.inf}, r"^DataBurstPacket\.interval: inf is not finite"),
        ({"ttl_s": 0.0004}, r"^DataBurstPacket\.ttl: 0 ms, must be at least 1$"),
        ({"ttl_s": 65.536}, r"^DataBurstPacket\.ttl: 65536 out of range"),
        ({"hops": 256}, r"^DataBurstPacket\.hops: 256 out of range"),
        ({"payload_bytes": 0}, r"^DataBurstPacket\.payload_bytes: 0, must be at least 1$"),
        ({"payload_bytes": 65536}, r"^DataBurstPacket\.payload_bytes: 65536 out of range"),
    ],
)
def test_unencodable_values_are_refused(change: dict[str, Any], message: str) -> None:
    with pytest.raises(WireFormatError, match=message) as info:
        replace(PACKET, **change).encode()
    assert "\n" not in str(info.value)


def test_from_burst_refuses_what_cannot_be_sent() -> None:
    with pytest.raises(WireFormatError, match=r"^DataBurstPacket\.gen_time: nan is not finite"):
        DataBurstPacket.from_burst(replace(BURST, gen_time_s=math.nan), 1, 2, 3, 1500)
    with pytest.raises(WireFormatError, match=r"^DataBurstPacket\.hops: 256 out of range"):
        DataBurstPacket.from_burst(replace(BURST, hops=256), 1, 2, 3, 1500).encode()
    with pytest.raises(WireFormatError, match=r"^DataBurstPacket\.ttl: 65600 out of range"):
        DataBurstPacket.from_burst(replace(BURST, ttl_s=65.6), 1, 2, 3, 1500).encode()
