"""Collision avoidance shared by the mobility models.

Each call predicts the deciding UAV and every neighbour ``lookahead_s`` ahead along straight
lines (the neighbour from its last Hello, dead-reckoned). If the nearest predicted neighbour
is closer than ``distance_m``, the UAV gets a short waypoint: ``away_m`` sideways (to the
side of its heading away from that neighbour) plus ``forward_m`` along its heading, so it
sidesteps without reversing. The authors' BS-CAP code uses a 1 s look-ahead, a
sqrt(2) x 200 m (about 280 m) threshold and 60 m + 60 m legs (those are the defaults), but
adds the full "away" vector, which head-on cancels the forward leg; hence the sideways part.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from uav_agent.mobility.grid import Vec2
from uav_agent.mobility.records import Decision, NeighbourView, OwnState, Reason


@dataclass(frozen=True, slots=True)
class AvoidanceParams:
    """Collision-avoidance parameters.

    Attributes:
        enabled: whether to avoid at all.
        distance_m: predicted separation below which to avoid, metres.
        lookahead_s: how far ahead positions are predicted, seconds.
        away_m: length of the avoidance leg away from the neighbour, metres.
        forward_m: length of the leg along the own heading, metres.
        push_away: see the field.
    """

    enabled: bool = True
    distance_m: float = 280.0
    lookahead_s: float = 1.0
    away_m: float = 60.0
    forward_m: float = 60.0
    push_away: bool = False
    """The whole vector away from the neighbour (BS-CAP's published code), not only its part
    across the own heading."""


@dataclass(frozen=True, slots=True)
class Avoidance:
    """An avoidance waypoint and the neighbour it avoids."""

    waypoint: Vec2
    node_id: int
    predicted_separation_m: float


def avoidance_waypoint(
    now: float,
    own: OwnState,
    neighbours: Sequence[NeighbourView],
    params: AvoidanceParams,
) -> Avoidance | None:
    """The avoidance waypoint for the closest predicted conflict, or None if there is none.

    Ties between equally close neighbours go to the lowest node id (deterministic).
    """
    if not params.enabled or not neighbours:
        return None
    t = now + params.lookahead_s
    ve, vn = own.velocity
    me = (own.position[0] + ve * params.lookahead_s, own.position[1] + vn * params.lookahead_s)
    best: tuple[float, int, Vec2] | None = None
    for nb in neighbours:  # one pass over the neighbour list
        if nb.node_id == own.node_id:
            continue
        them = nb.predicted_position(t)
        sep = math.hypot(me[0] - them[0], me[1] - them[1])
        if sep < params.distance_m and (best is None or (sep, nb.node_id) < best[:2]):
            best = (sep, nb.node_id, them)
    if best is None:
        return None
    sep, node_id, them = best
    fwd = (math.sin(own.heading_rad), math.cos(own.heading_rad))
    if params.push_away:
        # The authors' push: away from the neighbour's predicted point plus the own heading.
        # Head-on the two cancel and the waypoint lands on the UAV, which then replans at once.
        away = ((me[0] - them[0]) / sep, (me[1] - them[1]) / sep) if sep > 1e-9 else fwd
        wp = (
            own.position[0] + params.away_m * away[0] + params.forward_m * fwd[0],
            own.position[1] + params.away_m * away[1] + params.forward_m * fwd[1],
        )
        return Avoidance(waypoint=wp, node_id=node_id, predicted_separation_m=sep)
    right = (fwd[1], -fwd[0])
    # Only the part of "away" across the heading is used: a fixed wing cannot back off,
    # and in a head-on encounter away + forward would cancel and put the waypoint on the
    # UAV itself. Head-on, tail-on or coincident: break right (rules of the air).
    lat = 0.0
    if sep > 1e-9:
        away = ((me[0] - them[0]) / sep, (me[1] - them[1]) / sep)
        lat = away[0] * right[0] + away[1] * right[1]
    sign = -1.0 if lat <= -1e-6 else 1.0
    side = (sign * right[0], sign * right[1])
    wp = (
        own.position[0] + params.away_m * side[0] + params.forward_m * fwd[0],
        own.position[1] + params.away_m * side[1] + params.forward_m * fwd[1],
    )
    return Avoidance(waypoint=wp, node_id=node_id, predicted_separation_m=sep)


def avoidance_decision(
    now: float, own: OwnState, neighbours: Sequence[NeighbourView], params: AvoidanceParams
) -> tuple[list[NeighbourView], Decision | None]:
    """The first rule of every model: the neighbours other than ``own`` and, when one is
    predicted too close, the decision to sidestep it (None otherwise)."""
    others = [nb for nb in neighbours if nb.node_id != own.node_id]
    avoid = avoidance_waypoint(now, own, others, params)
    if avoid is None:
        return others, None
    return others, Decision(avoid.waypoint, Reason.AVOID_COLLISION, avoided_node=avoid.node_id)
