"""A node's part of the route map: its flow's route and pipe and its TC-Pipe mask.

The in-process engine reads it from every live node at the snapshot instant; a SITL agent
reports it to the ground station. Both then draw the same map (``gcs.results.snapshot``).
"""

from __future__ import annotations

from typing import Any

from uav_agent.core.mesh_node import MeshNode
from uav_agent.mesh.hello import MaskAnnouncement
from uav_agent.mobility.mask import MaskOrientation


def mask_entry(mask: MaskAnnouncement, half_cells: tuple[int, int]) -> dict[str, Any]:
    """A TC-Pipe mask as the route map draws it."""
    orientation = "east-west" if mask.orientation == MaskOrientation.EAST_WEST else "north-south"
    return {
        "cell": list(mask.centre_cell),
        "orientation": orientation,
        "half_long": half_cells[0],
        "half_short": half_cells[1],
    }


def route_map_part(node: MeshNode, now: float) -> dict[str, Any]:
    """``route`` and ``pipe`` (when its flow has a route) and ``mask`` (when it announces
    one), as plain data; keys are left out when the node has none."""
    out: dict[str, Any] = {}
    route = node.routing.active_route(node.node_id)
    if route:
        out["route"] = list(route)
        pipe = node.routing.pipe_nodes(node.node_id)
        if pipe:
            out["pipe"] = list(pipe)
    mask = node.routing.mask(now)
    if mask is not None:
        out["mask"] = mask_entry(mask, node.params.mask_half_cells)
    return out
