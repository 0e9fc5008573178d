"""Names a scenario chooses variants by; each is the key of a registry elsewhere."""

from __future__ import annotations

from enum import StrEnum

__all__ = [
    "AvoidancePush",
    "BsConnectivity",
    "MobilityModel",
    "PheromoneMerge",
    "RoutingScheme",
    "TargetSet",
]


class RoutingScheme(StrEnum):
    """Routing scheme (paper, section "Simulation Results"): the name used in the figures."""

    AODV = "aodv"
    PIPE = "pipe"
    TC_PIPE = "tc-pipe"
    RELAY = "relay"
    CONCOV_PIPE = "concov-pipe"


class MobilityModel(StrEnum):
    """Mobility model. ``auto`` takes the model the routing scheme is defined with."""

    AUTO = "auto"
    BS_CAP = "bs-cap"
    CONCOV = "concov"
    RANDOM_WAYPOINT = "random-waypoint"


class BsConnectivity(StrEnum):
    """How BS-CAP decides that a candidate waypoint keeps the UAV connected to the BS."""

    ORACLE = "oracle"
    """The BS-CAP authors' published rule on the global graph of every UAV's next waypoint
    (ground truth; a simulation device, not deployable). The paper's numbers come from it."""
    DISTRIBUTED = "distributed"
    """From the UAV's own Hellos: planned hop counts over announced next waypoints."""
    GOSSIP = "gossip"
    """The published candidate test on the UAV's own picture of every next waypoint, built
    from Hellos and the planned-points shares its neighbours relay (ages bounded)."""
    ONE_HOP = "one-hop"
    """The earlier local rule: within R of the BS or of a routed neighbour's next waypoint."""


class PheromoneMerge(StrEnum):
    """What a Hello carries of the sender's pheromone map, merged by element-wise maximum."""

    PATCH = "patch"
    WHOLE_MAP = "whole-map"


class AvoidancePush(StrEnum):
    """Which way a collision-avoidance waypoint pushes the UAV."""

    SIDEWAYS = "sideways"
    AWAY = "away"


class TargetSet(StrEnum):
    """The paper's target location sets (figure "Target locations")."""

    C1 = "C1"
    C2 = "C2"
    C3 = "C3"
    C4 = "C4"
    C5 = "C5"
    C6 = "C6"
