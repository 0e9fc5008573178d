"""TC-Pipe: Pipe routing plus topology control (paper Algorithm 1).

Every active-route node except the BS counts its live 1-hop neighbours other than its
upstream and downstream nodes on the route. At or below ``tc_threshold`` (Th = 2) it
announces a pheromone mask in its Hello: centred on its own cell, long side perpendicular to
the upstream -> downstream vector
(:func:`~uav_agent.mobility.mask.orientation_for_route`); above it, it retracts the mask.

Decisions:

* The source is a route node too (the paper: every node but the BS); it has no upstream
  node, so its own position stands in for that end (and for a downstream node missing from
  its neighbour table). Neighbour positions are their Hello positions carried to ``now``.
* The check runs on the maintenance tick (every ``active_link_window_s``, the Hello period,
  while the node carries a flow) and whenever the set of routes it carries changes, so a
  node that leaves the route retracts at once. ``mask(now)`` returns the last result.
* A node on several routes announces one mask (the Hello has one): that of the lowest
  flow id whose count is at or below Th.
* Records: ``mask_on`` when a mask appears, ``mask_off`` when it goes; a mask that moves
  (new cell, orientation or flow) is a ``mask_off`` of the old one then a ``mask_on`` of
  the new, so each on/off pair describes one rectangle. ``cell`` is ``[ix, iy]`` (clamped
  to the map, as the Hello carries it) and ``orientation`` the lower-case name
  (``east_west``, ``north_south``).
"""

from __future__ import annotations

import numpy as np

from uav_agent.mesh.hello import MaskAnnouncement
from uav_agent.mobility.grid import Vec2
from uav_agent.mobility.mask import orientation_for_route
from uav_agent.routing.base import ROUTED_STATES, NodeView, RoutingParams
from uav_agent.routing.neighbourhood import neighbour_position
from uav_agent.routing.pipe import PipeRouting

Mask = tuple[int, MaskAnnouncement]
"""(flow id, announcement)."""


class TcPipeRouting(PipeRouting):
    """TC-Pipe at one node."""

    def __init__(self, node: NodeView, params: RoutingParams, rng: np.random.Generator) -> None:
        super().__init__(node, params, rng)
        self._mask: Mask | None = None
        """The mask announced now, with the flow it is for."""

    def mask(self, now: float) -> MaskAnnouncement | None:
        return None if self._mask is None else self._mask[1]

    def _roles(self, now: float) -> list[tuple[int, int | None, int]]:
        """(flow, upstream or None at the source, downstream) for every route carried."""
        roles: list[tuple[int, int | None, int]] = []
        for flow_id in sorted(self.sources):
            flow = self.sources[flow_id]
            if flow.state in ROUTED_STATES and flow.route is not None:
                roles.append((flow_id, None, flow.route[1]))
        for entry in self.table.live(now):
            if entry.is_relay_hop and entry.next_hop is not None:
                roles.append((entry.flow_id, entry.prev_hop, entry.next_hop))
        return sorted(roles, key=lambda r: r[0])

    def _wanted_mask(self, now: float) -> Mask | None:
        if self.node.is_bs:
            return None
        own = self.node.own_state()
        if own is None:
            return None
        live = self.node.neighbours.live(now)

        def where(nid: int | None) -> Vec2:
            rec = None if nid is None else self.node.neighbours.get(nid, now)
            return own.position if rec is None else neighbour_position(rec, now)

        for flow_id, up, down in self._roles(now):
            others = sum(1 for rec in live if rec.node_id not in (up, down))
            if others <= self.params.tc_threshold:
                grid = self.params.grid
                cell = grid.clamp_cell(*grid.cell_of(*own.position))
                orientation = orientation_for_route(where(up), where(down))
                return flow_id, MaskAnnouncement(cell, orientation)
        return None

    def _update_mask(self, now: float) -> None:
        wanted = self._wanted_mask(now)
        if wanted == self._mask:
            return
        if self._mask is not None:
            self._record_mask(now, "mask_off", self._mask)
        if wanted is not None:
            self._record_mask(now, "mask_on", wanted)
        self._mask = wanted

    def _record_mask(self, now: float, kind: str, mask: Mask) -> None:
        flow_id, ann = mask
        self._record(
            now,
            kind,
            {
                "flow": flow_id,
                "cell": [ann.centre_cell[0], ann.centre_cell[1]],
                "orientation": ann.orientation.name.lower(),
            },
        )

    def _route_changed(self, now: float) -> None:
        super()._route_changed(now)
        self._update_mask(now)

    def _tick(self, now: float) -> None:
        super()._tick(now)
        self._update_mask(now)
