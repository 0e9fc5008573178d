"""ConCov mobility: potential fields for coverage (repulsion) and BS connectivity (attraction).

The original is not public; this follows the paper's description (algorithms.md):

    heading = normalise((1 - omega) * (sum of repulsions) + omega * attraction)

* Repulsion from each 1-hop neighbour: along the line from the neighbour to the UAV, with
  magnitude ``1 - d / R`` (1 when touching, 0 at the radio range). Neighbours are
  dead-reckoned to ``now`` from their last Hello.
* Repulsion from each map edge closer than ``edge_range_m``: along the inward normal, with
  magnitude ``edge_gain * (1 - d / edge_range_m)`` (growing past ``edge_gain`` outside).
* Attraction: a unit vector toward the neighbour announcing the lowest hop count to the BS
  (ties: lowest id), applied only while it is farther than ``attract_fraction * R``.

The waypoint is ``lookahead_m`` ahead along that heading, re-computed on every call (a
continuous field, not waypoint-to-waypoint). With no force acting the UAV holds its heading.
Collision avoidance (shared with BS-CAP) runs first.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from uav_agent.mobility.collision import AvoidanceParams, avoidance_decision
from uav_agent.mobility.grid import Grid, Vec2
from uav_agent.mobility.pheromone import BoolGrid, PheromoneMap
from uav_agent.mobility.records import Decision, NeighbourView, OracleView, OwnState, Reason


@dataclass(frozen=True, slots=True)
class ConcovParams:
    """ConCov parameters.

    Attributes:
        radio_range_m: R, metres; neighbour repulsion falls to 0 at R.
        omega: weight of the attraction against the repulsion (paper: 0.5).
        attract_fraction: the attraction acts beyond this fraction of R (0.6).
        edge_range_m: map edges repel within this distance, metres.
        edge_gain: edge repulsion magnitude at the edge (relative to a touching neighbour).
        lookahead_m: distance of the waypoint ahead along the computed heading, metres.
        min_force: below this resultant magnitude no force is taken to act.
        avoidance_enabled, avoidance_distance_m, avoidance_lookahead_s, avoidance_away_m,
        avoidance_forward_m: collision avoidance, as in :class:`BscapParams`.
    """

    radio_range_m: float = 1000.0
    omega: float = 0.5
    attract_fraction: float = 0.6
    edge_range_m: float = 300.0
    edge_gain: float = 2.0
    lookahead_m: float = 200.0
    min_force: float = 1e-6
    avoidance_enabled: bool = True
    avoidance_distance_m: float = 280.0
    avoidance_lookahead_s: float = 1.0
    avoidance_away_m: float = 60.0
    avoidance_forward_m: float = 60.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.omega <= 1.0:
            raise ValueError("ConcovParams: omega must lie in [0, 1]")
        if self.radio_range_m <= 0 or self.edge_range_m <= 0 or self.lookahead_m <= 0:
            raise ValueError("ConcovParams: ranges and lookahead must be positive")

    @property
    def avoidance(self) -> AvoidanceParams:
        """The collision-avoidance parameters."""
        return AvoidanceParams(
            enabled=self.avoidance_enabled,
            distance_m=self.avoidance_distance_m,
            lookahead_s=self.avoidance_lookahead_s,
            away_m=self.avoidance_away_m,
            forward_m=self.avoidance_forward_m,
        )


def neighbour_repulsion(me: Vec2, others: Sequence[Vec2], radio_range_m: float) -> Vec2:
    """Sum over neighbours of ``unit(me - p) * max(0, 1 - d / R)``; coincident ones add 0."""
    if not others:
        return (0.0, 0.0)
    diff = np.asarray(me, dtype=np.float64) - np.asarray(others, dtype=np.float64).reshape(-1, 2)
    d = np.hypot(diff[:, 0], diff[:, 1])
    mag = np.clip(1.0 - d / radio_range_m, 0.0, None)
    with np.errstate(invalid="ignore", divide="ignore"):
        unit = np.where(d[:, None] > 0, diff / d[:, None], 0.0)
    total = (unit * mag[:, None]).sum(axis=0)
    return (float(total[0]), float(total[1]))


def edge_repulsion(me: Vec2, grid: Grid, edge_range_m: float, gain: float) -> Vec2:
    """Inward push from every edge closer than ``edge_range_m``."""
    e, n = me

    def push(d: float) -> float:
        return gain * (1.0 - d / edge_range_m) if d < edge_range_m else 0.0

    return (push(e) - push(grid.width_m - e), push(n) - push(grid.height_m - n))


def concov_heading(
    now: float,
    own: OwnState,
    neighbours: Sequence[NeighbourView],
    grid: Grid,
    params: ConcovParams,
) -> Vec2:
    """The (unnormalised) ConCov resultant force at the UAV."""
    others = [nb for nb in neighbours if nb.node_id != own.node_id]
    me = own.position
    rep_n = neighbour_repulsion(
        me, [nb.predicted_position(now) for nb in others], params.radio_range_m
    )
    rep_e = edge_repulsion(me, grid, params.edge_range_m, params.edge_gain)
    att = (0.0, 0.0)
    routed = [nb for nb in others if nb.hop_count is not None]
    if routed:
        best = min(routed, key=lambda nb: (nb.hop_count, nb.node_id))
        q = best.predicted_position(now)
        d = math.hypot(q[0] - me[0], q[1] - me[1])
        if d > params.attract_fraction * params.radio_range_m:
            att = ((q[0] - me[0]) / d, (q[1] - me[1]) / d)
    w = params.omega
    return (
        (1.0 - w) * (rep_n[0] + rep_e[0]) + w * att[0],
        (1.0 - w) * (rep_n[1] + rep_e[1]) + w * att[1],
    )


class ConcovModel:
    """ConCov as a :class:`uav_agent.mobility.registry.MobilityModel` (ignores pheromone,
    mask and oracle: ConCov's coverage comes from neighbour repulsion alone)."""

    __slots__ = ("params",)

    def __init__(self, params: ConcovParams | None = None) -> None:
        self.params = params if params is not None else ConcovParams()

    @property
    def name(self) -> str:
        return "concov"

    def next_waypoint(
        self,
        now: float,
        own: OwnState,
        neighbours: Sequence[NeighbourView],
        pheromone: PheromoneMap,
        rng: np.random.Generator,
        *,
        mask: BoolGrid | None = None,
        oracle: OracleView | None = None,
    ) -> Decision:
        others, avoid = avoidance_decision(now, own, neighbours, self.params.avoidance)
        if avoid is not None:
            return avoid
        fx, fy = concov_heading(now, own, others, pheromone.grid, self.params)
        mag = math.hypot(fx, fy)
        look = self.params.lookahead_m
        if mag < self.params.min_force:
            ux, uy = math.sin(own.heading_rad), math.cos(own.heading_rad)
            reason = Reason.HOLD_HEADING
        else:
            ux, uy = fx / mag, fy / mag
            reason = Reason.POTENTIAL_FIELD
        return Decision((own.position[0] + look * ux, own.position[1] + look * uy), reason)
