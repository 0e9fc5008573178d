"""What the plots need from the resolved scenario dict: name, cell size, BS and targets.

Missing keys fall back to the schema's defaults, so a hand-made or older scenario dict
still plots.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from uav_agent.config import TargetsConfig, WorldConfig, target_set_positions

__all__ = ["MapGeometry", "map_geometry"]

Point = tuple[float, float]


@dataclass(frozen=True, slots=True)
class MapGeometry:
    """Scenario name, map extent and cell side (m), BS and target positions (east, north m)."""

    name: str
    width_m: float
    height_m: float
    cell_m: float
    bs: Point
    targets: tuple[Point, ...]

    @property
    def shape(self) -> tuple[int, int]:
        """Shape ``(ny, nx)`` of an array over the map's cells."""
        return round(self.height_m / self.cell_m), round(self.width_m / self.cell_m)


def map_geometry(scenario: Mapping[str, Any]) -> MapGeometry:
    """Read the plot geometry out of a scenario dict (``scenario_to_dict`` layout)."""
    world = scenario.get("world") or {}
    default_world = WorldConfig()
    bs = world.get("bs_position_m", default_world.bs_position_m)
    targets_section = scenario.get("targets") or {}
    named = targets_section.get("set", TargetsConfig().set)
    if named is not None:
        targets = target_set_positions(str(named))
    else:
        targets = tuple(targets_section.get("positions_m", ()))
    return MapGeometry(
        name=str(scenario.get("name", "")),
        width_m=float(world.get("width_m", default_world.width_m)),
        height_m=float(world.get("height_m", default_world.height_m)),
        cell_m=float(world.get("cell_m", default_world.cell_m)),
        bs=(float(bs[0]), float(bs[1])),
        targets=tuple((float(e), float(n)) for e, n in targets),
    )
