"""Reading mesh frames: the one place a core turns received bytes into a packet, and the
shared pheromone bookkeeping of every mesh node.

Decoding is memoised on the frame's bytes: a broadcast reaches many nodes of the in-process
engine as the very same bytes, and a decoded Hello is an immutable value, so sharing it
changes nothing but the cost.
"""

from __future__ import annotations

import logging
from collections import Counter
from functools import lru_cache

from uav_agent.mesh.hello import Hello
from uav_agent.mesh.packet_types import (
    HEADER_SIZE,
    MAGIC,
    PacketType,
    WireFormatError,
    peek_type,
)
from uav_agent.mesh.pheromone_map import PheromoneMapShare, WidePheromoneMapShare
from uav_agent.mesh.planned_points import PlannedPointsShare
from uav_agent.mesh.routing_packets import CONTROL_DECODERS, ControlPacket
from uav_agent.mobility.pheromone import (
    FloatGrid,
    PheromoneMap,
    dequantise,
    dequantise_bits,
    dequantised_patch,
    quantise,
    quantise_bits,
    unit_map,
)

log = logging.getLogger(__name__)


@lru_cache(maxsize=512)
def _decode_hello(data: bytes) -> Hello:
    return Hello.decode(data)


@lru_cache(maxsize=64)
def _decode_map(data: bytes) -> PheromoneMapShare:
    return PheromoneMapShare.decode(data)


@lru_cache(maxsize=64)
def _decode_wide_map(data: bytes) -> WidePheromoneMapShare:
    return WidePheromoneMapShare.decode(data)


@lru_cache(maxsize=256)
def _decode_planned(data: bytes) -> PlannedPointsShare:
    return PlannedPointsShare.decode(data)


@lru_cache(maxsize=256)
def _decode_control(data: bytes, kind: PacketType) -> ControlPacket:
    return CONTROL_DECODERS[kind].decode(data)


MapShare = PheromoneMapShare | WidePheromoneMapShare
MeshPacket = Hello | MapShare | PlannedPointsShare | ControlPacket

_MAP_VALUES_KEPT = 8
_map_values_memo: list[tuple[MapShare, FloatGrid]] = []
"""The values of the last few map shares merged, by packet identity: a decoded share is one
object for all its receivers (memoised decoding above), and the receivers of one broadcast
merge it one after the other."""


def _map_values(packet: MapShare) -> FloatGrid:
    """A map share's values, dequantised and clipped to [0, 1] once per packet (read-only)."""
    for held, values in _map_values_memo:
        if held is packet:
            return values
    if isinstance(packet, WidePheromoneMapShare):
        values = unit_map(dequantise_bits(packet.codes, packet.bits))
    else:
        values = unit_map(dequantise(packet.codes))
    # Holding the packet keeps its identity from being reused while it is in the memo.
    _map_values_memo.insert(0, (packet, values))
    del _map_values_memo[_MAP_VALUES_KEPT:]
    return values


def read_frame(data: bytes, counters: Counter[str], who: str) -> MeshPacket | None:
    """The packet in ``data``, or None (counted: ignored types, malformed frames)."""
    try:
        # The type byte is enough to dispatch; the (memoised) decoders check the header.
        kind = data[2] if len(data) > HEADER_SIZE and data[0] == MAGIC else -1
        if kind == PacketType.HELLO:
            return _decode_hello(bytes(data))
        if kind == PacketType.PHEROMONE_MAP:
            return _decode_map(bytes(data))
        if kind == PacketType.PHEROMONE_MAP_WIDE:
            return _decode_wide_map(bytes(data))
        if kind == PacketType.PLANNED_POINTS:
            return _decode_planned(bytes(data))
        if kind in CONTROL_DECODERS:
            return _decode_control(bytes(data), PacketType(kind))
        peek_type(data)  # a bad header raises here: malformed, not merely ignored
        counters["frames_ignored"] += 1
        return None
    except WireFormatError as exc:
        counters["frames_malformed"] += 1
        log.debug("%s: dropped a malformed frame: %s", who, exc)
        return None


def merge_heard(
    pheromone: PheromoneMap,
    packet: Hello | MapShare,
    whole_map: bool,
    counters: Counter[str],
) -> None:
    """Fold a neighbour's pheromone into ours: its Hello's patch, or its whole map."""
    if isinstance(packet, Hello):
        # The same Hello reaches every receiver: its values are looked up once (memoised).
        pheromone.merge_dequantised(packet.patch_centre_cell, dequantised_patch(packet.patch))
    elif whole_map:
        pheromone.merge_unit_map(_map_values(packet))
    else:
        counters["maps_ignored"] += 1


def map_share(node_id: int, now: float, pheromone: PheromoneMap, bits: int = 6) -> bytes:
    """Our whole map as a packet, for the whole-map merge option: 6-bit codes (type 8) or
    the wide share's 8 or 16 bits (type 11)."""
    if bits == 6:
        return PheromoneMapShare(node_id, now, quantise(pheromone.values)).encode()
    codes = quantise_bits(pheromone.values, bits)
    return WidePheromoneMapShare(node_id, now, bits, codes).encode()
