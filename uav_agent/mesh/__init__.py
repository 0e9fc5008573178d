"""Mesh: packet codecs and the neighbour table. Sans-IO: bytes in, bytes out, ``now`` passed."""

from uav_agent.mesh.hello import Hello, MaskAnnouncement, NeighbourEntry, patch_from_array
from uav_agent.mesh.neighbours import (
    NeighbourParams,
    NeighbourRecord,
    NeighbourTable,
    hello_interval,
)
from uav_agent.mesh.packet_types import PacketHeader, PacketType, WireFormatError, peek_type

__all__ = [
    "Hello",
    "MaskAnnouncement",
    "NeighbourEntry",
    "NeighbourParams",
    "NeighbourRecord",
    "NeighbourTable",
    "PacketHeader",
    "PacketType",
    "WireFormatError",
    "hello_interval",
    "patch_from_array",
    "peek_type",
]
