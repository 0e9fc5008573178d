"""Mobility: the grid, the repel-pheromone map and the waypoint-choosing models.

Sans-IO and deterministic: time and randomness come in as arguments (``now``, a seeded
``numpy.random.Generator``). Maps are numpy arrays indexed ``[iy, ix]``.
"""

from uav_agent.mobility.bscap import BscapModel, BscapParams, select_waypoint
from uav_agent.mobility.concov import ConcovModel, ConcovParams
from uav_agent.mobility.grid import Cell, Grid, Vec2
from uav_agent.mobility.mask import MaskOrientation, combine_masks, mask_rectangle
from uav_agent.mobility.pheromone import PheromoneMap
from uav_agent.mobility.random_waypoint import RandomWaypointModel, RandomWaypointParams
from uav_agent.mobility.records import (
    CandidateScore,
    Decision,
    NeighbourView,
    OracleView,
    OwnState,
    Reason,
)
from uav_agent.mobility.registry import (
    MobilityModel,
    available_models,
    create_mobility_model,
    register_mobility_model,
)

__all__ = [
    "BscapModel",
    "BscapParams",
    "CandidateScore",
    "Cell",
    "ConcovModel",
    "ConcovParams",
    "Decision",
    "Grid",
    "MaskOrientation",
    "MobilityModel",
    "NeighbourView",
    "OracleView",
    "OwnState",
    "PheromoneMap",
    "RandomWaypointModel",
    "RandomWaypointParams",
    "Reason",
    "Vec2",
    "available_models",
    "combine_masks",
    "create_mobility_model",
    "mask_rectangle",
    "register_mobility_model",
    "select_waypoint",
]
