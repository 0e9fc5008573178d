"""The UAV agent core: one UAV's companion-computer brain, as a sans-IO state machine.

Inputs are calls with ``now``: ``on_telemetry`` (the UAV's own autopilot), ``on_frame`` (a
mesh frame received), ``on_target_seen`` (its own sensor) and ``handle_timer``. Outputs are
drained by the adapter: ``frames_to_send()``, ``commands()`` (autopilot commands),
``records()`` (for logs and metrics) and ``get_timer()`` (the next deadline). The core knows
only what this UAV could know in the air: nothing here reads another node's true state.

The same object runs in the in-process engine and in a ``uav-agent`` process.
"""

from __future__ import annotations

import math
from enum import StrEnum

import numpy as np

from uav_agent.core.io import Command, GoTo, Loiter, Telemetry
from uav_agent.core.mesh_node import MeshNode
from uav_agent.core.params import AgentParams
from uav_agent.mesh.hello import Hello, patch_from_array
from uav_agent.mesh.neighbours import NO_PLANNED_ROUTE, PlannedRoute
from uav_agent.mobility.grid import Cell, Vec2
from uav_agent.mobility.mask import MaskOrientation, combine_masks
from uav_agent.mobility.pheromone import BoolGrid
from uav_agent.mobility.records import OracleView, OwnState, PlannedView, Reason
from uav_agent.mobility.registry import MobilityModel, create_mobility_model
from uav_agent.routing.base import OwnState as RoutingOwnState
from uav_agent.routing.base import RoutingScheme
from uav_agent.routing.relay import RelayRouting


class Role(StrEnum):
    SEARCH = "search"
    """Covering the map with the mobility model."""
    TARGET = "target"
    """Circling a target it found, for the rest of the run."""
    RELAY = "relay"
    """Relay scheme: circling its own point while it holds a relay role."""
    HOME = "home"
    """Below En_th with ``return_to_bs``: circling the BS."""


class UavAgent(MeshNode):
    """One UAV's agent core. ``rng`` is its own seeded generator, its only randomness."""

    def __init__(self, node_id: int, params: AgentParams, rng: np.random.Generator) -> None:
        super().__init__(node_id, params, rng, is_bs=False, who=f"node {node_id}")
        self.model: MobilityModel = create_mobility_model(
            params.mobility_model, params.mobility_params
        )
        self.role = Role.SEARCH
        self.telemetry: Telemetry | None = None
        self.cell: Cell | None = None
        self.waypoint: Vec2 | None = None
        self.target_cell: Cell | None = None
        self.target_id: int | None = None
        # Only for the mobility model's named oracle option, set by an engine that has it.
        self.oracle: OracleView | None = None
        self._next_control = params.start_time_s
        self._commands: list[Command] = []
        self._mask_key: tuple[tuple[Cell, MaskOrientation], ...] = ()
        self._mask_grid: BoolGrid | None = None
        # What the last Hello announced of the plan: next-waypoint cell and planned route.
        self._announced: tuple[Cell | None, PlannedRoute] | None = None
        # The last motion command handed to the adapter (its loiter circle is announced).
        self._motion: Command | None = None
        # Only the Relay scheme hands out relay points; the others need no look per frame.
        self._may_relay = type(self.routing).relay_point is not RoutingScheme.relay_point

    # --- inputs -----------------------------------------------------------------------------

    def on_telemetry(self, now: float, telemetry: Telemetry) -> None:
        self.telemetry = telemetry
        grid = self.params.grid
        e, n = telemetry.position
        if not grid.in_map(e, n):
            self.cell = None
            return
        cell = grid.cell_of(e, n)
        if cell != self.cell:
            # Entering a cell scans it: the repel pheromone there is set to 1.
            self.cell = cell
            self.pheromone.deposit(cell)

    def on_frame(self, now: float, data: bytes, sender: int | None = None) -> None:
        super().on_frame(now, data, sender)
        # A relay role taken on this frame (Relay's RREP): circle at once, not at the next
        # control tick; the link test assumed the plane circles from where it forwarded the
        # RREQ, and every second of straight flight first adds about v / 2 to its reach.
        if (
            self._may_relay
            and self.role is Role.SEARCH
            and self.routing.relay_point(now) is not None
        ):
            tel = self.telemetry
            if tel is not None:
                self._roles(now, tel)

    def on_target_seen(self, now: float, target_id: int, cell: Cell) -> None:
        """The UAV's sensor sees a target in ``cell`` (the cell the UAV is scanning).

        It becomes that target's UAV unless a neighbour announces it already circles it.
        """
        if self.role is Role.TARGET:
            return
        for rec in self.neighbours.live(now):
            if rec.hello.monitoring_target and rec.hello.next_waypoint_cell == cell:
                return
        self.role = Role.TARGET
        self.target_id = target_id
        self.target_cell = cell
        centre = self.params.grid.cell_centre(*cell)
        self.waypoint = centre
        self._commands.append(Loiter(centre, self.params.loiter_radius_m, self.params.altitude_m))
        self._record(now, "target_found", target=target_id, cell=list(cell))
        self.start_source(now)

    def own_state(self) -> RoutingOwnState | None:
        tel = self.telemetry
        if tel is None:
            return None
        loiter = self.loiter_circle()  # link lifetimes to a loitering node follow its circle
        if loiter is None:
            return RoutingOwnState(tel.position, tel.velocity, _energy_pct(tel))
        return RoutingOwnState(tel.position, tel.velocity, _energy_pct(tel), *loiter)

    # --- timers -----------------------------------------------------------------------------

    def get_timer(self) -> float:
        return min(self._mesh_deadline(), self._next_control)

    def handle_timer(self, now: float) -> None:
        self._mesh_timers(now)
        if now + 1e-9 >= self._next_control:
            self._control(now)
            self._next_control = now + self.params.control_period_s
            if self._can_trigger_hello() and self._plan(now) != self._announced:
                # Others score their candidates on this node's plan: tell them now.
                self._trigger_hello(now)

    def _own_cell(self) -> Cell | None:
        return self.cell

    def _planned_cell(self) -> Cell | None:
        return self._announced_cell()

    def _planned_view(self, now: float) -> PlannedView | None:
        """The gossip rule's picture of every other UAV's next waypoint (cell centres)."""
        if self.planned_map is None:
            return None
        centre = self.params.grid.cell_centre
        return PlannedView({n: centre(*c) for n, c in self.planned_map.cells(now).items()})

    def _control(self, now: float) -> None:
        tel = self.telemetry
        if tel is None or self.role is Role.TARGET or self.role is Role.HOME:
            return
        if self._roles(now, tel):
            return
        ve, vn = tel.velocity
        speed = math.hypot(ve, vn)
        own = OwnState(
            self.node_id, tel.position, math.atan2(ve, vn) % (2 * math.pi), speed, self.waypoint
        )
        views = self.neighbours.mobility_views(now, self.params.grid)
        decision = self.model.next_waypoint(
            now,
            own,
            views,
            self.pheromone,
            self.rng,
            mask=self._heard_masks(now),
            oracle=self.oracle,
            planned=self._planned_view(now),
        )
        if decision.reason == Reason.KEEP and self.waypoint is not None:
            return
        wp = decision.waypoint
        self.waypoint = wp
        self._commands.append(GoTo(wp, self._aim(tel.position, wp), self.params.altitude_m))
        self.counters["waypoints"] += 1
        self._record(now, "waypoint", reason=str(decision.reason), waypoint=[wp[0], wp[1]])

    def _roles(self, now: float, tel: Telemetry) -> bool:
        """Relay duty and the return home; True when they, not the mobility model, decide."""
        p = self.params
        if p.return_to_bs_below_threshold and tel.battery_pct <= p.energy_threshold_pct:
            self.role = Role.HOME
            self.waypoint = p.bs_position
            self._commands.append(Loiter(p.bs_position, p.loiter_radius_m, p.altitude_m))
            self._record(now, "return_to_bs", battery_pct=tel.battery_pct)
            return True
        point = self.routing.relay_point(now)
        if point is not None:
            if self.role is not Role.RELAY or self.waypoint != point:
                self.role = Role.RELAY
                self.waypoint = point
                # Relay: the scheme's circle (through its position, smallest steady radius).
                radius, clockwise = p.loiter_radius_m, True
                if isinstance(self.routing, RelayRouting):
                    circle = self.routing.relay_circle(now)
                    if circle is not None:
                        radius = circle[1]
                    clockwise = self.routing.relay_clockwise(now)
                self._commands.append(Loiter(point, radius, p.altitude_m, clockwise))
            return True
        if self.role is Role.RELAY:
            # Released: back to covering from where it is.
            self.role = Role.SEARCH
            self.waypoint = None
        return False

    def _heard_masks(self, now: float) -> BoolGrid | None:
        """Union of the TC-Pipe masks the live neighbours announce (cached per mask set)."""
        key = tuple(
            sorted(
                (r.hello.mask.centre_cell, r.hello.mask.orientation)
                for r in self.neighbours.live(now)
                if r.hello.mask is not None
            )
        )
        if key != self._mask_key:
            self._mask_key = key
            half_long, half_short = self.params.mask_half_cells
            self._mask_grid = combine_masks(self.params.grid, key, half_long, half_short)
        return self._mask_grid

    def _aim(self, here: Vec2, wp: Vec2) -> Vec2:
        de, dn = wp[0] - here[0], wp[1] - here[1]
        d = math.hypot(de, dn)
        if d < 1e-6 or self.params.aim_beyond_m <= 0:
            return wp
        k = self.params.aim_beyond_m / d
        return (wp[0] + de * k, wp[1] + dn * k)

    # --- Hello ------------------------------------------------------------------------------

    def _announced_cell(self) -> Cell | None:
        """The next-waypoint cell the Hello announces (a target UAV: its target's cell)."""
        if self.role is Role.TARGET:
            return self.target_cell
        grid = self.params.grid
        if self.waypoint is not None and grid.in_map(*self.waypoint):
            return grid.cell_of(*self.waypoint)
        return None

    def _plan(self, now: float) -> tuple[Cell | None, PlannedRoute]:
        """The next-waypoint cell and planned route this node would announce now.

        The planned route is measured from the announced cell's centre (what receivers see
        of the plan), else from the current position."""
        cell = self._announced_cell()
        tel = self.telemetry
        if cell is not None:
            point = self.params.grid.cell_centre(*cell)
        elif tel is not None:
            point = tel.position
        else:
            return (None, NO_PLANNED_ROUTE)
        route = self.neighbours.planned_route(
            now, point, self.params.grid, self.params.radio_range_m
        )
        return (cell, route)

    def loiter_circle(self) -> tuple[Vec2, float] | None:
        """The circle this UAV was last commanded to loiter on, or None (flying to points)."""
        motion = self._commands[-1] if self._commands else self._motion
        if isinstance(motion, Loiter):
            return (motion.centre, motion.radius_m)
        return None

    def _make_hello(self, now: float) -> Hello | None:
        if self.telemetry is None:
            return None
        grid = self.params.grid
        tel = self.telemetry
        centre = grid.clamp_cell(*grid.cell_of(*tel.position))
        plan = self._plan(now)
        self._announced = plan
        wp_cell, planned = plan
        loiter = self.loiter_circle()
        # Positional, in Hello's field order (one per Hello sent; keywords cost more).
        return Hello(
            self.node_id,
            now,
            tel.position,
            tel.velocity,
            centre,
            patch_from_array(self.pheromone.extract_patch(centre)),
            self.neighbours.hop_count(now),
            _energy_pct(tel),
            self.routing.interfering_links(now),
            wp_cell,
            self.routing.mask(now),
            tuple(self.routing.neighbour_list(now)),
            self.role is Role.TARGET,
            self.neighbours.bs_seq(now),
            planned.hop_count,
            planned.parent,
            planned.seq,
            None if loiter is None else loiter[0],
            0.0 if loiter is None else loiter[1],
            self.neighbours.planned_neighbours(now),
        )

    # --- outputs ----------------------------------------------------------------------------

    def commands(self) -> list[Command]:
        out, self._commands = self._commands, []
        if out:
            self._motion = out[-1]
        return out


def _energy_pct(tel: Telemetry) -> float:
    """Residual energy En as the mesh announces it: the battery level, within 0..100 %."""
    return max(0.0, min(100.0, tel.battery_pct))
