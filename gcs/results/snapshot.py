"""The route map snapshot, assembled from the nodes' parts (schema: gcs.results.routing_plots).

One function for the in-process engine and for a SITL run, so both write the same map.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any


def assemble_snapshot(
    t: float,
    parts: Mapping[int, Mapping[str, Any]],
    positions: Mapping[int, tuple[float, float]],
    targets: Iterable[tuple[float, float]],
    cell_m: float,
) -> dict[str, Any]:
    """The snapshot at ``t`` of the live nodes' ``parts`` (``uav_agent.core.route_map``),
    placed at ``positions`` (the live nodes' true positions, the BS's included).

    A route can name a node that died since its owner last heard of it: such a route is
    left out, and such a node is left out of its pipe, since the map cannot place it.
    """
    routes = {
        str(k): list(p["route"])
        for k, p in sorted(parts.items())
        if "route" in p and all(n in positions for n in p["route"])
    }
    pipes = {
        str(k): [n for n in p["pipe"] if n in positions]
        for k, p in sorted(parts.items())
        if "pipe" in p
    }
    return {
        "t": float(t),
        "positions": {str(k): [float(x), float(y)] for k, (x, y) in sorted(positions.items())},
        "routes": routes,
        "pipes": {k: v for k, v in pipes.items() if v},
        "masks": [dict(p["mask"]) for _, p in sorted(parts.items()) if "mask" in p],
        "targets": [[float(e), float(n)] for e, n in targets],
        "cell_m": float(cell_m),
    }
