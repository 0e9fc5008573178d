"""The emulated target sensor: a searching UAV sees a target when it scans the target's cell.

A real UAV would have a camera; simulation stands it in with the scenario's target list. Both
the in-process engine and a ``uav-agent`` process use this one rule, so a target is found at
the same instant in either.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from uav_agent.core.agent import Role, UavAgent
from uav_agent.mobility.grid import Cell, Vec2


class TargetSensor:
    """Looks for the targets whose cells are ``target_cells`` (index = target id)."""

    def __init__(self, cell_m: float, target_cells: Sequence[Cell]) -> None:
        self.cell_m = cell_m
        self.target_cells = list(target_cells)

    def look(self, agent: UavAgent, now: float, position: Vec2) -> bool:
        """Tell ``agent`` what it sees from ``position``; True if it became a target UAV."""
        if not self.target_cells or agent.role is not Role.SEARCH:
            return False
        cell = (math.floor(position[0] / self.cell_m), math.floor(position[1] / self.cell_m))
        for target_id, tc in enumerate(self.target_cells):
            if tc == cell:
                agent.on_target_seen(now, target_id, cell)
        return agent.target_id is not None
