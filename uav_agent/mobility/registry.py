"""Mobility models by name, and the protocol the agent core calls them through.

The agent core calls :meth:`MobilityModel.next_waypoint` every control step with the current
time, its own state, its live neighbours, its pheromone map and its seeded generator, and
flies to ``Decision.waypoint``. A model decides itself when to re-plan (BS-CAP and random
waypoint keep their waypoint until within the acceptance radius, ConCov re-plans every
call) and returns ``Reason.KEEP`` otherwise. Models hold only their parameters: all state
arrives in the arguments, so one instance may serve many UAVs.

Register a new model with :func:`register_mobility_model`; build one with
:func:`create_mobility_model` (parameters default to the model's parameter dataclass).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from uav_agent.mobility.bscap import BscapModel, BscapParams
from uav_agent.mobility.concov import ConcovModel, ConcovParams
from uav_agent.mobility.pheromone import BoolGrid, PheromoneMap
from uav_agent.mobility.random_waypoint import RandomWaypointModel, RandomWaypointParams
from uav_agent.mobility.records import Decision, NeighbourView, OracleView, OwnState, PlannedView


class MobilityModel(Protocol):
    """What the agent core needs from a mobility model."""

    @property
    def name(self) -> str:
        """The registry name."""
        ...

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
        """Where to fly now.

        Args:
            now: current time, seconds.
            own: the deciding UAV's state (``own.waypoint`` None before the first decision).
            neighbours: live neighbours from Hellos.
            pheromone: the UAV's own repel-pheromone map (also carries the grid).
            rng: the UAV's seeded generator; the only source of randomness.
            mask: TC-Pipe mask, True where pheromone counts as 0 for scoring.
            oracle: global next waypoints, for BS-CAP's oracle connectivity option only.
            planned: the UAV's own picture of the next waypoints, for BS-CAP's gossip rule.
        """
        ...


@dataclass(frozen=True, slots=True)
class _Entry:
    params_type: type[Any]
    build: Callable[[Any], MobilityModel]


_REGISTRY: dict[str, _Entry] = {}


def register_mobility_model(
    name: str, params_type: type[Any], build: Callable[[Any], MobilityModel]
) -> None:
    """Register ``build(params)`` under ``name``; ``params_type()`` must give defaults."""
    if name in _REGISTRY:
        raise ValueError(f"mobility model {name!r} is already registered")
    _REGISTRY[name] = _Entry(params_type, build)


def available_models() -> tuple[str, ...]:
    """Registered model names, sorted."""
    return tuple(sorted(_REGISTRY))


def params_type(name: str) -> type[Any]:
    """The parameter dataclass of model ``name`` (for the scenario loader)."""
    return _lookup(name).params_type


def create_mobility_model(name: str, params: object | None = None) -> MobilityModel:
    """Build model ``name`` with ``params`` (its parameter dataclass) or the defaults."""
    entry = _lookup(name)
    if params is None:
        params = entry.params_type()
    elif not isinstance(params, entry.params_type):
        raise TypeError(
            f"mobility model {name!r} takes {entry.params_type.__name__}, "
            f"not {type(params).__name__}"
        )
    return entry.build(params)


def _lookup(name: str) -> _Entry:
    try:
        return _REGISTRY[name]
    except KeyError:
        known = ", ".join(available_models())
        raise KeyError(f"unknown mobility model {name!r} (known: {known})") from None


register_mobility_model("bs-cap", BscapParams, BscapModel)
register_mobility_model("concov", ConcovParams, ConcovModel)
register_mobility_model("random-waypoint", RandomWaypointParams, RandomWaypointModel)
