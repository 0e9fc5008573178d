"""Plain inputs and outputs of the mobility models.

Everything here is a frozen value: the agent core builds an :class:`OwnState` and a list of
:class:`NeighbourView` from its autopilot telemetry and neighbour table, calls a model, and
gets a :class:`Decision` back (the waypoint to fly to plus a record for the log).
Units: metres, seconds, m/s, radians. Headings are compass headings: clockwise from north.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from enum import StrEnum

from uav_agent.mobility.grid import Cell, Vec2
from uav_agent.values import fast_frozen_init


@fast_frozen_init
@dataclass(frozen=True, slots=True)
class OwnState:
    """The deciding UAV's own state.

    Attributes:
        node_id: this node's id.
        position: current ``(e, n)``, metres.
        heading_rad: compass heading of the velocity, radians clockwise from north.
        speed_mps: ground speed, m/s.
        waypoint: the waypoint currently flown to, or None at start (nothing chosen yet).
    """

    node_id: int
    position: Vec2
    heading_rad: float
    speed_mps: float
    waypoint: Vec2 | None = None

    @property
    def velocity(self) -> Vec2:
        """Velocity ``(ve, vn)`` in m/s from heading and speed."""
        return (
            self.speed_mps * math.sin(self.heading_rad),
            self.speed_mps * math.cos(self.heading_rad),
        )


@fast_frozen_init
@dataclass(frozen=True, slots=True)
class NeighbourView:
    """What a UAV knows of one neighbour, from that neighbour's last Hello.

    Attributes:
        node_id: the neighbour's id.
        position: its ``(e, n)`` at ``fix_time_s``, metres.
        velocity: its ``(ve, vn)``, m/s.
        fix_time_s: when ``position`` was valid (the Hello's reception time), seconds.
        next_waypoint: centre of its announced next-waypoint cell, or None (e.g. the BS);
            models then use its position.
        hop_count: its announced hop count to the BS (BS = 0), or None when it has no route.
        planned_hop_count: its announced planned hop count (hops to the BS over announced
            next waypoints), or None when it announces none *or* the receiver may not count
            it: the planned route rests on the receiver itself, or is stale (see
            :meth:`uav_agent.mesh.neighbours.NeighbourTable.planned_route`).
        loiter_centre: the centre of the circle it announces it loiters on, or None.
        loiter_radius_m: that circle's radius, metres (0 when not loitering).
        planned_beyond: the next waypoints (cell centres) of the UAVs it announces as its
            planned neighbours, less the receiver itself and those resting on the receiver:
            BS-connected planned points two hops away.
    """

    node_id: int
    position: Vec2
    velocity: Vec2
    fix_time_s: float
    next_waypoint: Vec2 | None
    hop_count: int | None
    planned_hop_count: int | None = None
    loiter_centre: Vec2 | None = None
    loiter_radius_m: float = 0.0
    planned_beyond: tuple[Vec2, ...] = ()

    def predicted_position(self, t: float) -> Vec2:
        """Dead-reckoned position at time ``t`` (straight line at constant velocity)."""
        dt = t - self.fix_time_s
        return (self.position[0] + self.velocity[0] * dt, self.position[1] + self.velocity[1] * dt)

    @property
    def planned_position(self) -> Vec2:
        """Announced next waypoint, else current position (what degree is measured from)."""
        return self.next_waypoint if self.next_waypoint is not None else self.position


@dataclass(frozen=True, slots=True)
class OracleView:
    """Global knowledge for the *oracle* BS-connectivity rule only (not available in flight).

    Attributes:
        next_waypoints: every UAV's current next waypoint by node id (the deciding UAV's own
            entry, if present, is ignored). The BS comes from the model's parameters.
    """

    next_waypoints: Mapping[int, Vec2]


@dataclass(frozen=True, slots=True)
class PlannedView:
    """What the *gossip* BS-connectivity rule knows: the next waypoints this UAV has heard
    of, from Hellos and relayed planned-points shares, none older than the map's age limit
    (:class:`uav_agent.mesh.planned_map.PlannedMap`). Its own knowledge, unlike
    :class:`OracleView`.

    Attributes:
        next_waypoints: the other UAVs' next waypoints (cell centres) by node id.
    """

    next_waypoints: Mapping[int, Vec2]


class Reason(StrEnum):
    """Why a waypoint was chosen (logged with every decision)."""

    KEEP = "keep"
    """Still flying to the current waypoint."""
    START = "start"
    """No waypoint yet: least-pheromone of all eight directions."""
    EDGE = "edge"
    """Within the edge margin and heading out: least-pheromone of all eight directions."""
    NO_FORWARD_CANDIDATE = "no-forward-candidate"
    """All five forward candidates are off the map: least-pheromone of all eight."""
    BEST_CONNECTED = "best-connected"
    """Best score among the BS-connected candidates."""
    STEER_TO_ROUTE = "steer-to-route"
    """No candidate is BS-connected: the candidate nearest the lowest-hop neighbour."""
    NO_ROUTE_BEST = "no-route-best"
    """No route to the BS at all: best score, connectivity ignored."""
    STEER_TO_BS = "steer-to-bs"
    """No route at all and ``return_to_bs_without_route``: the candidate nearest the BS."""
    AVOID_COLLISION = "avoid-collision"
    """A neighbour is predicted too close: a short waypoint away from it."""
    POTENTIAL_FIELD = "potential-field"
    """ConCov: along the resultant of exploration, separation and cohesion."""
    HOLD_HEADING = "hold-heading"
    """ConCov: no force acts, carry on along the current heading."""
    RANDOM = "random"
    """Random-waypoint baseline: a new uniformly random cell."""


@fast_frozen_init
@dataclass(frozen=True, slots=True)
class CandidateScore:
    """One scored candidate waypoint (for the decision log).

    Attributes:
        sector: compass sector 0..7 (0 = north, clockwise, 45 degrees each).
        cell: the candidate cell ``(ix, iy)`` (may be off the map).
        point: its centre, metres.
        in_map: whether the cell is on the map (off-map candidates are never chosen).
        pheromone: kernel-smoothed pheromone in ``[0, 1]`` (1 off the map).
        degree: weighted degree at the candidate (0 where not computed).
        alpha: connectivity weight (0 where not computed).
        score: ``alpha * (1 - pheromone)``, or ``1 - pheromone`` for the eight-direction rule.
        bs_connected: whether the candidate meets the BS-connectivity rule.
    """

    sector: int
    cell: Cell
    point: Vec2
    in_map: bool
    pheromone: float
    degree: float = 0.0
    alpha: float = 0.0
    score: float = 0.0
    bs_connected: bool = False


@fast_frozen_init
@dataclass(frozen=True, slots=True)
class Decision:
    """A model's answer: where to fly, and why.

    Attributes:
        waypoint: the waypoint to fly to, ``(e, n)`` metres.
        reason: why it was chosen.
        candidates: the candidates considered (empty when none were scored).
        chosen: index of the chosen candidate in ``candidates``, if one was chosen.
        avoided_node: id of the neighbour being avoided (``AVOID_COLLISION`` only).
    """

    waypoint: Vec2
    reason: Reason
    candidates: tuple[CandidateScore, ...] = ()
    chosen: int | None = None
    avoided_node: int | None = None


def waypoint_reached(
    own: OwnState, waypoint: Vec2, acceptance_m: float, pass_m: float, lookahead_s: float = 0.0
) -> bool:
    """Whether the UAV is done with ``waypoint``: within ``acceptance_m`` of it, or within
    ``pass_m`` of it with the waypoint behind (the plane flew past it), or (``lookahead_s`` >
    0) with its position ``lookahead_s`` ahead on its velocity within ``acceptance_m``: BS-CAP's
    published code replans from the position a step ahead, so the next candidates are often
    taken from the cell before the waypoint's.

    The second rule exists because a fixed wing at its bank limit cannot always pass within
    50 m of a waypoint two cells away at +-90 degrees (at 40 m/s and 45 degrees of bank the
    turn radius is 163 m); without it the UAV would circle such a waypoint forever.
    """
    de = waypoint[0] - own.position[0]
    dn = waypoint[1] - own.position[1]
    d = math.hypot(de, dn)
    if d <= acceptance_m:
        return True
    ve, vn = own.velocity
    if (
        lookahead_s > 0.0
        and math.hypot(de - ve * lookahead_s, dn - vn * lookahead_s) <= acceptance_m
    ):
        return True
    return d <= pass_m and de * ve + dn * vn < 0.0
