"""The radio layer: CBR traffic, the EDF MAC queue, demand-based TDMA and packet fates.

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
from uav_agent.radio.tdma import conflict_matrix, demand_shares, slots_per_frame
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
    "PacketLedger",
    "RadioLayer",
    "RadioParams",
    "Transmission",
    "TxQueue",
    "conflict_matrix",
    "demand_shares",
    "slots_per_frame",
]
