"""The DataBurst packet: one hop of a :class:`~uav_agent.radio.burst.DataBurst` between two
agent processes that emulate the radio over a software mesh.

A real radio carries each data packet as its own DATA frame
(:class:`~uav_agent.mesh.routing_packets.DataHeader`). The emulation carries a run of
``count`` consecutive constant-bit-rate packets of one flow in one frame instead, so that a
3.5 Mbit/s flow of 1500-byte packets costs one frame per burst rather than about 300 frames
a second. No payload travels: ``payload_bytes`` says how big each emulated packet is, for
the receiver's airtime and throughput accounting.

Wire layout (version 1), after the common 5-byte header (see
:mod:`uav_agent.mesh.packet_types`); offsets are into the body, all fields big-endian::

    off size field                 encoding
      0    2 sender_id             u16, the hop's sender
      2    2 next_hop_id           u16, the hop's receiver
      4    4 frame_seq             u32, link-layer frame number (the LinkAck quotes it)
      8    2 flow_id               u16, the flow (its source's id)
     10    4 first_seq             u32, sequence number of packet 0; the last packet's,
                                   first_seq + count - 1, must fit a u32 too
     14    2 count                 u16, packets in the burst, 1..65535
     16    4 gen_time              u32, ms, generation time of packet 0
     20    4 interval              u32, us, generation interval (0 = all at once)
     24    2 ttl                   u16, ms, each packet's time to live, 1..65535
     26    1 hops                  u8, links crossed before this hop
     27    2 payload_bytes         u16, bytes of each emulated packet, 1..65535

    body = 29 bytes; packet = 34 bytes.

Packet ``k`` of the burst (``0 <= k < count``) has sequence number ``first_seq + k``, was
generated at ``gen_time + k * interval`` and expires ``ttl`` after that, as in
:class:`~uav_agent.radio.burst.DataBurst`.

Quantisation: the generation time travels in 1 ms steps (up to about 49.7 days), the
interval in 1 us steps (up to about 71.6 min) and the TTL in 1 ms steps (up to 65.535 s);
each rounds to the nearest step. So after a hop, packet ``k``'s generation time can be off
by up to 0.5 ms + ``k`` * 0.5 us and its deadline by a further 0.5 ms. Python attributes are
SI (seconds); :meth:`DataBurstPacket.from_burst` quantises them, so a packet it builds equals
its own decoding.

Encoding is canonical: every byte string that decodes re-encodes to itself, and
``decode(encode(p)) == p`` for quantised values. Decoding bad bytes raises only
:class:`~uav_agent.mesh.packet_types.WireFormatError`, whose one-line message names the
packet and the field (``"DataBurstPacket.count: 0, must be at least 1"``).
"""

from __future__ import annotations

import operator
from dataclasses import dataclass

from uav_agent.mesh.codec import Reader, Writer, fixed_point
from uav_agent.mesh.packet_types import HEADER_SIZE, PacketType, WireFormatError, frame, unframe
from uav_agent.radio.burst import DataBurst

BODY_SIZE = 29
"""Body bytes of a DataBurst packet."""
PACKET_SIZE = HEADER_SIZE + BODY_SIZE
"""Whole packet, header included (34 bytes)."""

_NAME = "DataBurstPacket"
_U32_MAX = 0xFFFFFFFF
_MS = 1000.0
_US = 1_000_000.0

Data = bytes | bytearray | memoryview


def _check_values(first_seq: int, count: int, ttl_ms: int, payload_bytes: int) -> None:
    """The checks beyond each field's integer range, shared by encode and decode."""
    if count < 1:
        raise WireFormatError(f"{_NAME}.count: {count}, must be at least 1")
    if first_seq + count - 1 > _U32_MAX:
        raise WireFormatError(
            f"{_NAME}.count: last seq {first_seq} + {count} - 1 exceeds {_U32_MAX} (u32)"
        )
    if ttl_ms < 1:
        raise WireFormatError(f"{_NAME}.ttl: {ttl_ms} ms, must be at least 1")
    if payload_bytes < 1:
        raise WireFormatError(f"{_NAME}.payload_bytes: {payload_bytes}, must be at least 1")


@dataclass(frozen=True, slots=True)
class DataBurstPacket:
    """One hop of a data burst. Values are SI; encoding quantises them (module docstring).

    Attributes:
        sender_id: the node sending this hop.
        next_hop_id: the node receiving it.
        frame_seq: link-layer frame number, echoed by the receiver's LinkAck.
        flow_id: the flow (its source node's id).
        first_seq: sequence number of the burst's first packet.
        count: packets in the burst (at least 1).
        gen_time_s: generation time of the first packet, seconds (quantised to 1 ms).
        interval_s: generation interval, seconds (quantised to 1 us; 0 allowed).
        ttl_s: each packet's time to live, seconds (quantised to 1 ms; at least 1 ms).
        hops: links the burst crossed before this hop (0 on the source's first hop).
        payload_bytes: size of each emulated packet in bytes (e.g. 1500); none is carried.
    """

    sender_id: int
    next_hop_id: int
    frame_seq: int
    flow_id: int
    first_seq: int
    count: int
    gen_time_s: float
    interval_s: float
    ttl_s: float
    hops: int
    payload_bytes: int

    NAME = _NAME

    @classmethod
    def from_burst(
        cls,
        burst: DataBurst,
        sender_id: int,
        next_hop_id: int,
        frame_seq: int,
        payload_bytes: int,
    ) -> DataBurstPacket:
        """The packet carrying ``burst`` over one hop, its times quantised to their steps.

        Raises WireFormatError (naming the field) for a time that is not finite; ranges are
        checked by :meth:`encode`.
        """
        return cls(
            sender_id=sender_id,
            next_hop_id=next_hop_id,
            frame_seq=frame_seq,
            flow_id=burst.flow_id,
            first_seq=burst.first_seq,
            count=burst.count,
            gen_time_s=fixed_point(burst.gen_time_s, _MS, _NAME, "gen_time") / _MS,
            interval_s=fixed_point(burst.interval_s, _US, _NAME, "interval") / _US,
            ttl_s=fixed_point(burst.ttl_s, _MS, _NAME, "ttl") / _MS,
            hops=burst.hops,
            payload_bytes=payload_bytes,
        )

    def to_burst(self) -> DataBurst:
        """The burst this packet carries (``hops`` as sent: the receiver adds its own hop)."""
        return DataBurst(
            flow_id=self.flow_id,
            first_seq=self.first_seq,
            count=self.count,
            gen_time_s=self.gen_time_s,
            interval_s=self.interval_s,
            ttl_s=self.ttl_s,
            hops=self.hops,
        )

    def encode(self) -> bytes:
        """The whole packet (header + body). Raises WireFormatError for unencodable values."""
        w = Writer(_NAME)
        w.u16(self.sender_id, "sender_id")
        w.u16(self.next_hop_id, "next_hop_id")
        w.u32(self.frame_seq, "frame_seq")
        w.u16(self.flow_id, "flow_id")
        w.u32(self.first_seq, "first_seq")
        w.u16(self.count, "count")
        gen_time = fixed_point(self.gen_time_s, _MS, _NAME, "gen_time")
        w.u32(gen_time, "gen_time")
        interval = fixed_point(self.interval_s, _US, _NAME, "interval")
        w.u32(interval, "interval")
        ttl = fixed_point(self.ttl_s, _MS, _NAME, "ttl")
        w.u16(ttl, "ttl")
        w.u8(self.hops, "hops")
        w.u16(self.payload_bytes, "payload_bytes")
        # The Writer accepted these, so they are integers (numpy ones become Python ints).
        first_seq, count = operator.index(self.first_seq), operator.index(self.count)
        _check_values(first_seq, count, ttl, operator.index(self.payload_bytes))
        return frame(PacketType.DATA_BURST, w.getvalue())

    @classmethod
    def decode(cls, data: Data) -> DataBurstPacket:
        """Parse a whole packet. Raises only WireFormatError."""
        r = Reader(unframe(data, PacketType.DATA_BURST), _NAME)
        sender_id = r.u16("sender_id")
        next_hop_id = r.u16("next_hop_id")
        frame_seq = r.u32("frame_seq")
        flow_id = r.u16("flow_id")
        first_seq = r.u32("first_seq")
        count = r.u16("count")
        gen_time = r.u32("gen_time")
        interval = r.u32("interval")
        ttl = r.u16("ttl")
        hops = r.u8("hops")
        payload_bytes = r.u16("payload_bytes")
        r.done()
        _check_values(first_seq, count, ttl, payload_bytes)
        return cls(
            sender_id=sender_id,
            next_hop_id=next_hop_id,
            frame_seq=frame_seq,
            flow_id=flow_id,
            first_seq=first_seq,
            count=count,
            gen_time_s=gen_time / _MS,
            interval_s=interval / _US,
            ttl_s=ttl / _MS,
            hops=hops,
            payload_bytes=payload_bytes,
        )
