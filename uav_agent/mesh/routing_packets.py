"""Wire formats of the routing packets: RREQ, RREP, RERR, Notify_Source, route setup, data
and link ACK.

Every packet is the common 5-byte header (:mod:`uav_agent.mesh.packet_types`) plus a body
drawn in each class's docstring; all multi-byte fields are big-endian, and SI values travel
as fixed-point integers like the Hello's: positions in cm, times in ms, lifetimes (LLT,
RLT) in 0.1 s steps (0..6553.5 s), energy in 0.01 % steps (0..10000 = 0..100 %).

An id list is a u8 count followed by that many u16 node ids (at most 255 ids).

Encoding is canonical: every byte string that decodes re-encodes to itself. Decoding bad
bytes raises only :class:`~uav_agent.mesh.packet_types.WireFormatError`, whose one-line
message names the packet and the field (``"Rreq.path: truncated ..."``).
"""

from __future__ import annotations

import dataclasses
import functools
import struct
from collections.abc import Sequence
from dataclasses import dataclass

from uav_agent.mesh.codec import Reader, Writer, fixed_point
from uav_agent.mesh.packet_types import PacketType, WireFormatError, frame, unframe
from uav_agent.values import fast_frozen_init

Vec2 = tuple[float, float]

ENERGY_MAX = 10000
"""Wire value of 100 % energy (0.01 % steps)."""
MAX_IDS = 255
"""Longest id list (u8 count)."""
DATA_FIXED_BODY_SIZE = 20
"""Body bytes of a data packet before its payload."""

Data = bytes | bytearray | memoryview


# Field helpers: each names the packet and field in its errors.


def _put_ms(w: Writer, seconds: float, field: str) -> None:
    w.u32(fixed_point(seconds, 1000.0, w.packet, field), field)


def _decis_value(w: Writer, seconds: float, field: str) -> int:
    return fixed_point(seconds, 10.0, w.packet, field)


def _put_decis(w: Writer, seconds: float, field: str) -> None:
    w.u16(_decis_value(w, seconds, field), field)


def _energy_value(w: Writer, pct: float, field: str) -> int:
    value = fixed_point(pct, 100.0, w.packet, field)
    if not 0 <= value <= ENERGY_MAX:
        raise WireFormatError(f"{w.packet}.{field}: {pct} % out of range 0..100")
    return value


def _put_energy(w: Writer, pct: float, field: str) -> None:
    w.u16(_energy_value(w, pct, field), field)


@functools.lru_cache(maxsize=4 * MAX_IDS)
def _u16s(count: int) -> struct.Struct:
    """``count`` big-endian u16 fields (id lists, link lists: at most 3 x 255)."""
    return struct.Struct(f">{count}H")


@functools.lru_cache(maxsize=MAX_IDS + 1)
def _node_layout(count: int) -> struct.Struct:
    """``count`` pipe nodes: u16 id, u16 energy, u8 IL each."""
    return struct.Struct(">" + "HHB" * count)


def _energy_of(r: Reader, value: int, field: str) -> float:
    if value > ENERGY_MAX:
        raise r.error(field, f"{value} exceeds {ENERGY_MAX} (100 %)")
    return value / 100.0


def _get_energy(r: Reader, field: str) -> float:
    return _energy_of(r, r.u16(field), field)


def _put_position(w: Writer, position: Vec2, field: str) -> None:
    w.i32(fixed_point(position[0], 100.0, w.packet, field), field)
    w.i32(fixed_point(position[1], 100.0, w.packet, field), field)


def _get_position(r: Reader, field: str) -> Vec2:
    return (r.i32(field) / 100.0, r.i32(field) / 100.0)


def _put_ids(w: Writer, ids: Sequence[int], field: str) -> None:
    if len(ids) > MAX_IDS:
        raise WireFormatError(f"{w.packet}.{field}: {len(ids)} ids, at most {MAX_IDS}")
    w.u8(len(ids), field)
    w.pack(_u16s(len(ids)), ids, field)


def _get_ids(r: Reader, field: str) -> tuple[int, ...]:
    count = r.u8(field)
    return r.unpack(_u16s(count), field)


def _put_count(w: Writer, n: int, field: str) -> None:
    if n > MAX_IDS:
        raise WireFormatError(f"{w.packet}.{field}: {n} entries, at most {MAX_IDS}")
    w.u8(n, field)


@dataclass(frozen=True, slots=True)
class Rreq:
    """Route request, forwarded hop by hop toward the destination (the BS).

    Body (24 + 2 n bytes, + 10 with the relay circle)::

        off size field            encoding
          0    2 origin_id        u16, the source (target UAV)
          2    4 rreq_id          u32, per-origin request number
          6    2 destination_id   u16, the BS
          8    1 hop_count        u8, hops travelled so far
          9    4 sender east      i32, cm (the previous hop's position: Pipe's rule)
         13    4 sender north     i32, cm
         17    2 il_r             u16, IL summed over the nodes so far
         19    2 rlt_r            u16, 0.1 s, min LLT over the links so far
         21    2 en_r             u16, 0.01 %, min En over the nodes so far (0..10000)
         23    1 n                u8, ids in path
         24   2n path             u16 each, the nodes traversed, origin first
    24+2n    4 circle east      i32, cm  } optional (version 3): the circle the sender
    28+2n    4 circle north     i32, cm  } flies if it becomes a relay (Relay scheme),
    32+2n    2 circle radius    u16, dm  } radius > 0; absent: no circle announced

    The relay circle is present iff the body is 10 bytes longer than ``24 + 2 n``: the
    previous hop's circle is then known exactly to the receiver, which tests the link for
    loitering against it (:mod:`uav_agent.routing.relay`).

    Attributes are SI: ``sender_position`` in metres, ``rlt_s`` in seconds,
    ``energy_pct`` in percent.
    """

    origin_id: int
    rreq_id: int
    destination_id: int
    hop_count: int
    sender_position: Vec2
    il_r: int
    rlt_s: float
    energy_pct: float
    path: tuple[int, ...]
    sender_circle: tuple[Vec2, float] | None = None
    """Relay: the circle (centre, radius in metres) the sender flies if it becomes a relay."""

    NAME = "Rreq"

    def encode(self) -> bytes:
        w = Writer(self.NAME)
        w.u16(self.origin_id, "origin_id")
        w.u32(self.rreq_id, "rreq_id")
        w.u16(self.destination_id, "destination_id")
        w.u8(self.hop_count, "hop_count")
        _put_position(w, self.sender_position, "sender_position")
        w.u16(self.il_r, "il_r")
        _put_decis(w, self.rlt_s, "rlt_r")
        _put_energy(w, self.energy_pct, "en_r")
        _put_ids(w, self.path, "path")
        if self.sender_circle is not None:
            centre, radius = self.sender_circle
            _put_position(w, centre, "sender_circle")
            dm = fixed_point(radius, 10.0, w.packet, "sender_circle")
            if dm <= 0:
                raise WireFormatError(f"{w.packet}.sender_circle: radius {radius} m must be > 0")
            w.u16(dm, "sender_circle")
        return frame(PacketType.RREQ, w.getvalue())

    @classmethod
    def decode(cls, data: Data) -> Rreq:
        r = Reader(unframe(data, PacketType.RREQ), cls.NAME)
        packet = cls(
            origin_id=r.u16("origin_id"),
            rreq_id=r.u32("rreq_id"),
            destination_id=r.u16("destination_id"),
            hop_count=r.u8("hop_count"),
            sender_position=_get_position(r, "sender_position"),
            il_r=r.u16("il_r"),
            rlt_s=r.u16("rlt_r") / 10.0,
            energy_pct=_get_energy(r, "en_r"),
            path=_get_ids(r, "path"),
        )
        if r.remaining():
            centre = _get_position(r, "sender_circle")
            dm = r.u16("sender_circle")
            if dm == 0:
                raise r.error("sender_circle", "radius 0 (a circle's radius is > 0)")
            packet = dataclasses.replace(packet, sender_circle=(centre, dm / 10.0))
        r.done()
        return packet


@dataclass(frozen=True, slots=True)
class Rrep:
    """Route reply, unicast by the BS back along the reverse route to the source.

    Body (16 + 2 n bytes)::

        off size field            encoding
          0    2 source_id        u16, the RREQ's origin
          2    4 rreq_id          u32, the answered RREQ's id
          6    2 destination_id   u16, the BS
          8    1 hop_count        u8, HC of the route
          9    2 il_r             u16, IL_R
         11    2 rlt_r            u16, 0.1 s, RLT_R
         13    2 en_r             u16, 0.01 %, En_R (0..10000)
         15    1 n                u8, ids in route
         16   2n route            u16 each, source first, BS last
    """

    source_id: int
    rreq_id: int
    destination_id: int
    hop_count: int
    il_r: int
    rlt_s: float
    energy_pct: float
    route: tuple[int, ...]

    NAME = "Rrep"

    def encode(self) -> bytes:
        w = Writer(self.NAME)
        w.u16(self.source_id, "source_id")
        w.u32(self.rreq_id, "rreq_id")
        w.u16(self.destination_id, "destination_id")
        w.u8(self.hop_count, "hop_count")
        w.u16(self.il_r, "il_r")
        _put_decis(w, self.rlt_s, "rlt_r")
        _put_energy(w, self.energy_pct, "en_r")
        _put_ids(w, self.route, "route")
        return frame(PacketType.RREP, w.getvalue())

    @classmethod
    def decode(cls, data: Data) -> Rrep:
        r = Reader(unframe(data, PacketType.RREP), cls.NAME)
        packet = cls(
            source_id=r.u16("source_id"),
            rreq_id=r.u32("rreq_id"),
            destination_id=r.u16("destination_id"),
            hop_count=r.u8("hop_count"),
            il_r=r.u16("il_r"),
            rlt_s=r.u16("rlt_r") / 10.0,
            energy_pct=_get_energy(r, "en_r"),
            route=_get_ids(r, "route"),
        )
        r.done()
        return packet


@dataclass(frozen=True, slots=True)
class Unreachable:
    """One RERR entry: a destination no longer reachable, with its sequence/rreq id."""

    destination_id: int
    seq: int


@dataclass(frozen=True, slots=True)
class Rerr:
    """Route error, sent toward the source when a link of a route breaks.

    Body (3 + 6 n bytes)::

        off size field            encoding
          0    2 reporter_id      u16, the node that detected the break
          2    1 n                u8, entries
          3   6n unreachable      each: u16 destination id, u32 sequence/rreq id
    """

    reporter_id: int
    unreachable: tuple[Unreachable, ...]

    NAME = "Rerr"

    def encode(self) -> bytes:
        w = Writer(self.NAME)
        w.u16(self.reporter_id, "reporter_id")
        _put_count(w, len(self.unreachable), "unreachable")
        for entry in self.unreachable:
            w.u16(entry.destination_id, "unreachable")
            w.u32(entry.seq, "unreachable")
        return frame(PacketType.RERR, w.getvalue())

    @classmethod
    def decode(cls, data: Data) -> Rerr:
        r = Reader(unframe(data, PacketType.RERR), cls.NAME)
        reporter_id = r.u16("reporter_id")
        count = r.u8("unreachable")
        entries = tuple(
            Unreachable(r.u16("unreachable"), r.u32("unreachable")) for _ in range(count)
        )
        r.done()
        return cls(reporter_id, entries)


@fast_frozen_init
@dataclass(frozen=True, slots=True)
class PipeNode:
    """A node of the pipe: id, residual energy (percent, 0.01 % steps) and IL."""

    node_id: int
    energy_pct: float
    il: int


@fast_frozen_init
@dataclass(frozen=True, slots=True)
class PipeLink:
    """A link of the pipe between nodes ``a`` and ``b``, with its LLT in seconds (0.1 s)."""

    a: int
    b: int
    llt_s: float


@dataclass(frozen=True, slots=True)
class NotifySource:
    """Notify_Source: the BS tells the source the pipe topology around its active route.

    Body (11 + 2 r + 5 m + 6 k bytes)::

        off       size field          encoding
          0          2 bs_id          u16
          2          2 source_id      u16
          4          4 send_time      u32, ms of the BS's clock
          8          1 r              u8, ids in route
          9         2r route          u16 each, the route in use, source first
          9+2r       1 m              u8, pipe nodes
         10+2r      5m nodes          each: u16 id, u16 En (0.01 %, 0..10000), u8 IL
         10+2r+5m    1 k              u8, pipe links
         11+2r+5m   6k links          each: u16 a, u16 b, u16 LLT (0.1 s)
    """

    bs_id: int
    source_id: int
    send_time_s: float
    route: tuple[int, ...]
    nodes: tuple[PipeNode, ...]
    links: tuple[PipeLink, ...]

    NAME = "NotifySource"

    def encode(self) -> bytes:
        w = Writer(self.NAME)
        w.u16(self.bs_id, "bs_id")
        w.u16(self.source_id, "source_id")
        _put_ms(w, self.send_time_s, "send_time")
        _put_ids(w, self.route, "route")
        _put_count(w, len(self.nodes), "nodes")
        node_fields: list[int] = []
        for node in self.nodes:
            node_fields += (node.node_id, _energy_value(w, node.energy_pct, "nodes"), node.il)
        w.pack(_node_layout(len(self.nodes)), node_fields, "nodes")
        _put_count(w, len(self.links), "links")
        link_fields: list[int] = []
        for link in self.links:
            link_fields += (link.a, link.b, _decis_value(w, link.llt_s, "links"))
        w.pack(_u16s(3 * len(self.links)), link_fields, "links")
        return frame(PacketType.NOTIFY_SOURCE, w.getvalue())

    @classmethod
    def decode(cls, data: Data) -> NotifySource:
        r = Reader(unframe(data, PacketType.NOTIFY_SOURCE), cls.NAME)
        bs_id = r.u16("bs_id")
        source_id = r.u16("source_id")
        send_time_s = r.u32("send_time") / 1000.0
        route = _get_ids(r, "route")
        n_nodes = r.u8("nodes")
        node_fields = r.unpack(_node_layout(n_nodes), "nodes")
        nodes = tuple(
            PipeNode(node_id, _energy_of(r, energy, "nodes"), il)
            for node_id, energy, il in zip(
                node_fields[0::3], node_fields[1::3], node_fields[2::3], strict=True
            )
        )
        n_links = r.u8("links")
        link_fields = r.unpack(_u16s(3 * n_links), "links")
        links = tuple(
            PipeLink(a, b, llt / 10.0)
            for a, b, llt in zip(
                link_fields[0::3], link_fields[1::3], link_fields[2::3], strict=True
            )
        )
        r.done()
        return cls(bs_id, source_id, send_time_s, route, nodes, links)


@dataclass(frozen=True, slots=True)
class DataHeader:
    """A data packet: its header fields and its payload.

    Body (20 + p bytes)::

        off size field            encoding
          0    2 flow_id          u16
          2    2 source_id        u16
          4    2 destination_id   u16
          6    4 seq              u32, per-flow sequence number
         10    4 gen_time         u32, ms, when the source generated the packet
         14    4 deadline         u32, ms, generation time + TTL (drop after)
         18    2 payload_length   u16, p; must equal the bytes that follow
         20    p payload          opaque bytes
    """

    flow_id: int
    source_id: int
    destination_id: int
    seq: int
    gen_time_s: float
    deadline_s: float
    payload: bytes

    NAME = "DataHeader"

    def encode(self) -> bytes:
        w = Writer(self.NAME)
        w.u16(self.flow_id, "flow_id")
        w.u16(self.source_id, "source_id")
        w.u16(self.destination_id, "destination_id")
        w.u32(self.seq, "seq")
        _put_ms(w, self.gen_time_s, "gen_time")
        _put_ms(w, self.deadline_s, "deadline")
        w.u16(len(self.payload), "payload_length")
        w.raw(bytes(self.payload))
        return frame(PacketType.DATA, w.getvalue())

    @classmethod
    def decode(cls, data: Data) -> DataHeader:
        r = Reader(unframe(data, PacketType.DATA), cls.NAME)
        flow_id = r.u16("flow_id")
        source_id = r.u16("source_id")
        destination_id = r.u16("destination_id")
        seq = r.u32("seq")
        gen_time_s = r.u32("gen_time") / 1000.0
        deadline_s = r.u32("deadline") / 1000.0
        length = r.u16("payload_length")
        payload = r.raw(length, "payload")
        r.done()
        return cls(flow_id, source_id, destination_id, seq, gen_time_s, deadline_s, payload)


@dataclass(frozen=True, slots=True)
class LinkAck:
    """Link-layer acknowledgement of a unicast frame (its loss signals a link break).

    Body (6 bytes)::

        off size field            encoding
          0    2 acker_id         u16, the node acknowledging
          2    4 frame_seq        u32, the acknowledged frame's sequence number
    """

    acker_id: int
    frame_seq: int

    NAME = "LinkAck"

    def encode(self) -> bytes:
        w = Writer(self.NAME)
        w.u16(self.acker_id, "acker_id")
        w.u32(self.frame_seq, "frame_seq")
        return frame(PacketType.ACK, w.getvalue())

    @classmethod
    def decode(cls, data: Data) -> LinkAck:
        r = Reader(unframe(data, PacketType.ACK), cls.NAME)
        packet = cls(r.u16("acker_id"), r.u32("frame_seq"))
        r.done()
        return packet


@dataclass(frozen=True, slots=True)
class RouteSetup:
    """Route setup / switch: the source installs ``route`` hop by hop toward the BS.

    Sent by the source to ``route[1]`` and forwarded along ``route``; each node on it sets
    its next hop for ``flow_id`` to the node after it (and its previous hop to the node
    before it). ``setup_id`` increases per setup of a flow, so a node keeps only the newest.

    Body (9 + 2 n bytes)::

        off size field            encoding
          0    2 flow_id          u16, the flow (its source's id)
          2    2 source_id        u16
          4    4 setup_id         u32, per-flow setup number
          8    1 n                u8, ids in route
          9   2n route            u16 each, source first, BS last
    """

    flow_id: int
    source_id: int
    setup_id: int
    route: tuple[int, ...]

    NAME = "RouteSetup"

    def encode(self) -> bytes:
        w = Writer(self.NAME)
        w.u16(self.flow_id, "flow_id")
        w.u16(self.source_id, "source_id")
        w.u32(self.setup_id, "setup_id")
        _put_ids(w, self.route, "route")
        return frame(PacketType.ROUTE_SETUP, w.getvalue())

    @classmethod
    def decode(cls, data: Data) -> RouteSetup:
        r = Reader(unframe(data, PacketType.ROUTE_SETUP), cls.NAME)
        packet = cls(
            flow_id=r.u16("flow_id"),
            source_id=r.u16("source_id"),
            setup_id=r.u32("setup_id"),
            route=_get_ids(r, "route"),
        )
        r.done()
        return packet


ControlPacket = Rreq | Rrep | Rerr | NotifySource | RouteSetup
"""The packets a routing scheme consumes (``RoutingScheme.on_packet``)."""

CONTROL_DECODERS: dict[PacketType, type[Rreq | Rrep | Rerr | NotifySource | RouteSetup]] = {
    PacketType.RREQ: Rreq,
    PacketType.RREP: Rrep,
    PacketType.RERR: Rerr,
    PacketType.NOTIFY_SOURCE: NotifySource,
    PacketType.ROUTE_SETUP: RouteSetup,
}
