"""Random-waypoint baseline: fly to a uniformly random cell centre, then pick another.

No pheromone, no connectivity; collision avoidance (shared with BS-CAP) is on by default so
that the baseline differs from the others only in how it explores.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from uav_agent.mobility.collision import AvoidanceParams, avoidance_decision
from uav_agent.mobility.pheromone import BoolGrid, PheromoneMap
from uav_agent.mobility.records import (
    Decision,
    NeighbourView,
    OracleView,
    OwnState,
    PlannedView,
    Reason,
    waypoint_reached,
)


@dataclass(frozen=True, slots=True)
class RandomWaypointParams:
    """Random-waypoint parameters.

    Attributes:
        acceptance_radius_m: a new waypoint is drawn within this distance of the current
            one, metres.
        avoidance_enabled, avoidance_distance_m, avoidance_lookahead_s, avoidance_away_m,
        avoidance_forward_m: collision avoidance, as in :class:`BscapParams`.
    """

    acceptance_radius_m: float = 50.0
    pass_radius_m: float = 250.0
    avoidance_enabled: bool = True
    avoidance_distance_m: float = 280.0
    avoidance_lookahead_s: float = 1.0
    avoidance_away_m: float = 60.0
    avoidance_forward_m: float = 60.0
    avoidance_push_away: bool = False

    @property
    def avoidance(self) -> AvoidanceParams:
        """The collision-avoidance parameters."""
        return AvoidanceParams(
            enabled=self.avoidance_enabled,
            distance_m=self.avoidance_distance_m,
            lookahead_s=self.avoidance_lookahead_s,
            away_m=self.avoidance_away_m,
            forward_m=self.avoidance_forward_m,
            push_away=self.avoidance_push_away,
        )


class RandomWaypointModel:
    """Random waypoint as a :class:`uav_agent.mobility.registry.MobilityModel`."""

    __slots__ = ("params",)

    def __init__(self, params: RandomWaypointParams | None = None) -> None:
        self.params = params if params is not None else RandomWaypointParams()

    @property
    def name(self) -> str:
        return "random-waypoint"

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
        planned: PlannedView | None = None,
    ) -> Decision:
        _, avoid = avoidance_decision(now, own, neighbours, self.params.avoidance)
        if avoid is not None:
            return avoid
        wp = own.waypoint
        if wp is not None and not waypoint_reached(
            own, wp, self.params.acceptance_radius_m, self.params.pass_radius_m
        ):
            return Decision(wp, Reason.KEEP)
        grid = pheromone.grid
        ix = int(rng.integers(grid.nx))
        iy = int(rng.integers(grid.ny))
        return Decision(grid.cell_centre(ix, iy), Reason.RANDOM)
