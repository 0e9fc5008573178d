"""The radio layer: CBR traffic, the EDF MAC queue, a conflict-free TDMA and packet fates.

See ``docs/radio.md`` for the model. Everything here is sans-IO: ``now`` is passed in.
"""

from uav_agent.radio.burst import DataBurst
from uav_agent.radio.layer import RadioLayer, RadioParams, Transmission
from uav_agent.radio.ledger import (
    DELIVERED,
    FATES,
    IN_FLIGHT,
    LINK,
    NO_ROUTE,
    QUEUE,
    TTL,
    PacketLedger,
)
from uav_agent.radio.queue import TxQueue
from uav_agent.radio.schedule import FrameSchedule, frame_schedule, frame_shares, whole_slots
from uav_agent.radio.tdma import conflict_matrix, slots_per_frame
from uav_agent.radio.traffic import CbrSource

__all__ = [
    "DELIVERED",
    "FATES",
    "IN_FLIGHT",
    "LINK",
    "NO_ROUTE",
    "QUEUE",
    "TTL",
    "CbrSource",
    "DataBurst",
    "FrameSchedule",
    "PacketLedger",
    "RadioLayer",
    "RadioParams",
    "Transmission",
    "TxQueue",
    "conflict_matrix",
    "frame_schedule",
    "frame_shares",
    "slots_per_frame",
    "whole_slots",
]
