"""Relay: AODV's shortest route, whose intermediate nodes stop covering and loiter.

Discovery, RERR and rediscovery are AODV's (:mod:`.aodv`). Every node that forwards an RREP
for a flow (not the source, not the BS) becomes a relay of that flow: its relay point is
the centre of the grid cell it is in at that moment, and ``relay_point(now)`` tells the
mobility layer to loiter there.

Decisions:

* The role lasts as long as the node's entry for the flow: it ends (``relay_off``) when the
  entry is removed, i.e. the link to the next hop breaks (the RERR goes upstream), a RERR
  comes from downstream, or ``route_timeout_s`` passes without the flow's traffic (the
  source moved to another route).
* A node forwarding a new RREP of a flow it already relays keeps its role; if it is in
  another cell by then, the point moves (``relay_off`` of the old point, ``relay_on`` of
  the new).
* A node relaying several flows loiters at the point of the lowest flow id.
* A node without telemetry at RREP time cannot tell its cell: it forwards the RREP but
  takes no relay role.
"""

from __future__ import annotations

import numpy as np

from uav_agent.mobility.grid import Vec2
from uav_agent.routing.aodv import AodvRouting
from uav_agent.routing.base import NodeView, RoutingParams
from uav_agent.routing.table import RouteEntry


class RelayRouting(AodvRouting):
    """Relay at one node."""

    def __init__(self, node: NodeView, params: RoutingParams, rng: np.random.Generator) -> None:
        super().__init__(node, params, rng)
        self._relay_points: dict[int, Vec2] = {}
        """flow -> where this node loiters for it."""

    def relay_point(self, now: float) -> Vec2 | None:
        points = self._relay_points
        return points[min(points)] if points else None

    def _entry_installed(self, now: float, entry: RouteEntry, old: RouteEntry | None) -> None:
        super()._entry_installed(now, entry, old)
        if not entry.is_relay_hop:
            return
        own = self.node.own_state()
        if own is None:
            self.counters["relay_without_telemetry"] += 1
            return
        grid = self.params.grid
        point = grid.cell_centre(*grid.cell_of(*own.position))
        held = self._relay_points.get(entry.flow_id)
        if held == point:
            return
        if held is not None:
            self._record_relay(now, "relay_off", entry.flow_id, held)
        self._relay_points[entry.flow_id] = point
        self._record_relay(now, "relay_on", entry.flow_id, point)

    def _entry_removed(self, now: float, entry: RouteEntry, why: str) -> None:
        super()._entry_removed(now, entry, why)
        point = self._relay_points.pop(entry.flow_id, None)
        if point is not None:
            self._record_relay(now, "relay_off", entry.flow_id, point)

    def _record_relay(self, now: float, kind: str, flow_id: int, point: Vec2) -> None:
        self._record(now, kind, {"flow": flow_id, "point": [point[0], point[1]]})
