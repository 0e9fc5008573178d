"""Relay: AODV's shortest route over links that survive loitering; its nodes become relays.

The paper: relays fly "a nearly circular trajectory within or around their current grid
cell to maintain the established route. Thus, a stable and permanent route ... When a relay
node fails, the above process is repeated". Discovery, RERR and rediscovery are AODV's
(:mod:`.aodv`); this module adds three things.

* **Links that survive loitering.** A node accepts an RREQ copy only if the link it came on
  stays in range while both ends loiter: with each end's circle centre ``c`` and *reach*
  ``rho`` (the farthest the plane gets from ``c``), ``|c_i - c_j| + rho_i + rho_j <= R -
  link_margin_m`` (the largest distance between two points of the two discs). A copy that
  fails is dropped before duplicate suppression, so a later copy over a shorter link can
  still be the first the node forwards: the first RREP is then the shortest route over such
  links. The BS applies the test too (its reach is 0). An end's circle: the BS its fixed
  position; a node announcing a loiter circle in its Hello (a target UAV, a relay) that
  circle; the source before its Hello says so (it has just found its target) its position
  at ``source_radius_m`` (it circles the centre of its cell: at most 71 m off, which the
  margin mostly covers); any other node would loiter at the position it
  forwarded the RREQ from (the RREQ's ``sender_position``; for itself, its own position) at
  the steady radius for its speed. A previous hop missing from the neighbour table cannot
  be vouched for: dropped.
* **Relays loiter at their own position**, at the smallest radius the plane holds steadily
  (:func:`steady_radius_m`): around it, or on a circle through it, tangent to their track,
  on the side nearer the previous hop's centre (:func:`tangent_circle`). On the tangent the
  plane is on its circle, heading along it, when it is told to loiter, so it gets only
  ``r + tangent_lag_s v`` from the centre (:func:`tangent_reach_m`); joining a circle
  centred on itself it flies out to about ``max(r, 2 r_min) + 1.6 v``, which at 40 m/s left
  links of at most 446 m and no route at all in the paper's 40 m/s settings. The tangent
  circle's centre is ``r`` off the position, so it is taken where it cannot lengthen a link
  (30 m/s and up at bank 60), and below that only for a link the centred one cannot keep
  (:meth:`RelayRouting._own_circles`). The circle is the one the node would fly from where
  it forwarded the RREQ its route was built from; a tangent one travels in that RREQ
  (``Rreq.sender_circle``; without it the receiver takes the centred circle at the
  ``sender_position``), so the next hop tests the link against the circle itself and the
  test holds exactly. A node already relaying (another flow) keeps its circle, which its
  test used.
* **The role lasts until a relay fails.** Route-table events do not end it: a RERR, a
  link-layer break or the entry's lapse drop the entry (AODV) but the node keeps circling,
  so that the source's new discovery finds the same chain still standing. A role ends
  (``relay_off`` with its ``reason``) only when

  - ``relay_lost``: the role's upstream or downstream neighbour is no longer heard (its
    Hellos stopped: it failed) -- a node can see a failure next to it, not beyond;
  - ``idle``: ``hold_s`` passed without the flow's data through this node: the source set
    up a new route without it (a relay further along failed), or has found none for that
    long;
  - ``energy``: own energy at or below En_th; the node also drops its entries and sends a
    RERR with the energy flag upstream, so the source rediscovers at once. Nodes at or
    below En_th forward no RREQ (they would be relays about to leave).

Decisions:

* Each flow's role is separate (``relay_on`` / ``relay_off`` per flow); the circle is set
  when the node takes its first role and kept while it holds any.
* A node without telemetry cannot tell where it is: it forwards no RREQ (AODV already) and
  takes no role.
* Why reach and not the radius: a plane told to circle the point it is at first flies out
  of the circle and turns back; fw_sim's L1 loiter (bank 60 deg, roll rate 90 deg/s, dt
  0.2 s) gets up to 80 m from the point at 20 m/s with r = 50 m, 198 m at 40 m/s with
  r = 104 m, i.e. up to ``max(r, 2 r_min)`` plus 1.6 s of flight at speeds of 15-40 m/s
  (:func:`loiter_reach_m`; docs/routing.md has the table).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from uav_agent.mesh.routing_packets import Rreq
from uav_agent.mobility.grid import Vec2
from uav_agent.routing.aodv import AodvRouting
from uav_agent.routing.base import NodeView, OwnState, RoutingParams
from uav_agent.routing.reactive import TIME_EPS_S
from uav_agent.routing.rerr import FlowError, make_rerrs
from uav_agent.routing.table import RouteEntry

GRAVITY_MPS2 = 9.80665


@dataclass(frozen=True, slots=True)
class RelayParams:
    """What the Relay scheme needs beyond AODV's parameters (scenario ``routing.relay_*``)."""

    max_bank_deg: float = 60.0
    """The planes' bank limit (the scenario's ``swarm.max_bank_deg``)."""
    radius_factor: float = 1.1
    """Steady loiter radius = this x the tightest turn v^2 / (g tan bank) (the spec: about
    1.1; fw_sim holds 1.1 r_min to 0.05 m from 30 m/s up; below that the floor applies)."""
    min_radius_cells: float = 0.5
    """... and at least this many cells (the spec: half a cell; fw_sim at 20 m/s, bank 60
    deg, holds 35 m to 1 m and 50 m to 0.02 m, but not 26 m, off by 12 m)."""
    settle_lag_s: float = 1.6
    """A plane told to loiter around the point it is at gets up to ``max(r, 2 r_min)`` plus
    this much flight from it while joining the circle (roll-in and L1 lag; fw_sim: 0.2-1.5 s
    at 15-40 m/s)."""
    tangent_lag_s: float = 1.1
    """A plane told to loiter on a circle through its position, tangent to its track, gets
    up to ``r`` plus this much flight from the centre (roll-in from either bank limit and L1
    lag; fw_sim: 0.37-1.03 s at 15-40 m/s, bank 45-60 deg)."""
    link_margin_m: float = 50.0
    """A loitering link must be this much shorter than R: a neighbour's announced circle may
    be up to a Hello period old, and the plane's circle is not exact."""
    source_radius_m: float = 100.0
    """The radius a target UAV circles its target's cell centre at (``swarm.loiter_radius_m``):
    the source's circle before its Hello announces it (its RREQ goes out on discovery)."""
    hold_s: float = 30.0
    """A role lapses after this long without its flow's data through the node."""
    check_period_s: float = 1.0
    """How often a relay checks its route neighbours, its traffic and its energy."""


def min_turn_radius_m(speed_mps: float, max_bank_deg: float) -> float:
    """The tightest coordinated turn, v^2 / (g tan bank), metres."""
    return speed_mps * speed_mps / (GRAVITY_MPS2 * math.tan(math.radians(max_bank_deg)))


def steady_radius_m(speed_mps: float, relay: RelayParams, cell_m: float) -> float:
    """The smallest loiter radius the plane holds steadily at this speed, metres."""
    tight = relay.radius_factor * min_turn_radius_m(speed_mps, relay.max_bank_deg)
    return max(tight, relay.min_radius_cells * cell_m)


def loiter_reach_m(radius_m: float, speed_mps: float, relay: RelayParams) -> float:
    """The farthest a plane loitering at ``radius_m`` gets from the circle's centre, the
    join from anywhere inside the circle included, metres."""
    turn = min_turn_radius_m(speed_mps, relay.max_bank_deg)
    return max(radius_m, 2.0 * turn) + relay.settle_lag_s * speed_mps


def tangent_reach_m(radius_m: float, speed_mps: float, relay: RelayParams) -> float:
    """The farthest a plane gets from the centre of a circle through its position, tangent
    to its track, when it starts to loiter on it, metres."""
    return radius_m + relay.tangent_lag_s * speed_mps


def tangent_circle(
    position: Vec2, velocity: Vec2, radius_m: float, toward: Vec2
) -> tuple[Vec2, bool]:
    """Centre and sense (clockwise?) of the circle of ``radius_m`` through ``position``,
    tangent to ``velocity``, on the side nearer ``toward`` (clockwise on a tie), rounded
    to the RREQ's resolution (cm) so that both ends of a link test the same centre."""
    speed = math.hypot(velocity[0], velocity[1])
    ue, un = velocity[0] / speed, velocity[1] / speed
    right = (position[0] + radius_m * un, position[1] - radius_m * ue)
    left = (position[0] - radius_m * un, position[1] + radius_m * ue)
    d_right = math.hypot(right[0] - toward[0], right[1] - toward[1])
    d_left = math.hypot(left[0] - toward[0], left[1] - toward[1])
    clockwise = d_right <= d_left
    centre = right if clockwise else left
    return ((round(centre[0] * 100.0) / 100.0, round(centre[1] * 100.0) / 100.0), clockwise)


@dataclass(frozen=True, slots=True)
class RelayCircle:
    """The circle a relay flies: centre, radius, sense, and how far the plane gets from
    the centre (its *reach*: :func:`tangent_reach_m` for a circle joined on its tangent,
    :func:`loiter_reach_m` for one joined from anywhere inside it)."""

    centre: Vec2
    radius_m: float
    clockwise: bool
    reach_m: float
    tangent: bool
    """Joined on its tangent (a new relay's circle): sent in the RREQs it forwards."""


def link_survives_loiter(
    centre_a: Vec2, reach_a: float, centre_b: Vec2, reach_b: float, limit_m: float
) -> bool:
    """Whether two planes, each within its reach of its centre, stay within ``limit_m``:
    the farthest two points of the discs are ``|c_a - c_b| + reach_a + reach_b`` apart."""
    d = math.hypot(centre_a[0] - centre_b[0], centre_a[1] - centre_b[1])
    return d + reach_a + reach_b <= limit_m


@dataclass(slots=True)
class RelayRole:
    """One flow's relay role at this node."""

    prev_hop: int
    next_hop: int
    last_traffic_s: float


class RelayRouting(AodvRouting):
    """Relay at one node (the BS included: it applies the link test to the last hop)."""

    def __init__(
        self,
        node: NodeView,
        params: RoutingParams,
        rng: np.random.Generator,
        relay: RelayParams | None = None,
    ) -> None:
        super().__init__(node, params, rng)
        self.relay = relay if relay is not None else RelayParams()
        self._roles: dict[int, RelayRole] = {}
        """flow -> this node's role for it."""
        self._circle: RelayCircle | None = None
        """The circle this node flies while it holds any role."""
        self._rreq_circles: dict[tuple[int, int], tuple[RelayCircle, float]] = {}
        """(origin, rreq id) -> the circle this node would fly from where it forwarded that
        RREQ, and when (insertion order is time order; pruned after ``rreq_cache_s``)."""
        self._forwarding: RelayCircle | None = None
        """The candidate circle of the RREQ copy being handled (set while it is forwarded)."""
        self._next_check = math.inf

    # --- what the agent reads ---------------------------------------------------------------

    def relay_point(self, now: float) -> Vec2 | None:
        circle = self._circle
        return None if circle is None else circle.centre

    def relay_circle(self, now: float) -> tuple[Vec2, float] | None:
        """Centre and radius of the circle this node must fly as a relay, or None."""
        circle = self._circle
        return None if circle is None else (circle.centre, circle.radius_m)

    def relay_clockwise(self, now: float) -> bool:
        """The sense of that circle (True when there is none)."""
        circle = self._circle
        return True if circle is None else circle.clockwise

    def relay_flows(self) -> tuple[int, ...]:
        """The flows this node relays now."""
        return tuple(sorted(self._roles))

    # --- the link test ------------------------------------------------------------------------

    def _own_circles(self, own: OwnState, toward: Vec2) -> tuple[RelayCircle, ...]:
        """The circles this node could fly as a relay of this route, the one to prefer
        first (the one it flies, if it circles already).

        A new relay either circles its position (no offset, the centred reach) or a circle
        through it, tangent to its track, on the side nearer ``toward`` (the previous hop's
        centre: that link gets shorter by up to ``r``, the next one longer by as much, and
        the reach is the smaller tangent one). When the tangent reach plus that ``r`` is
        still within the centred reach (30 m/s and up at bank 60), the tangent circle is no
        worse for any link and is the only choice; below, the centred circle comes first
        and the tangent one is taken only for a link the centred one cannot keep."""
        speed = math.hypot(*own.velocity)
        if self.node.is_bs:
            return (RelayCircle(self.params.bs_position, 0.0, True, 0.0, False),)
        if self._circle is not None:
            return (self._circle,)
        if own.loiter_centre is not None and own.loiter_radius_m > 0.0:
            # Circling already (its target, the BS): joined from anywhere inside.
            radius = own.loiter_radius_m
            reach = loiter_reach_m(radius, speed, self.relay)
            return (RelayCircle(own.loiter_centre, radius, True, reach, False),)
        radius = round(steady_radius_m(speed, self.relay, self.params.grid.cell_m) * 10.0) / 10.0
        centred = RelayCircle(
            own.position, radius, True, loiter_reach_m(radius, speed, self.relay), False
        )
        if speed <= 0.0:
            return (centred,)
        centre, clockwise = tangent_circle(own.position, own.velocity, radius, toward)
        tangent = RelayCircle(
            centre, radius, clockwise, tangent_reach_m(radius, speed, self.relay), True
        )
        if tangent.reach_m + radius <= centred.reach_m:
            return (tangent,)
        return (centred, tangent)

    def _prev_circle(self, now: float, prev_hop: int, p: Rreq) -> tuple[Vec2, float] | None:
        """The previous hop's centre and reach, or None if it is not a live neighbour."""
        rec = self.node.neighbours.get(prev_hop, now)
        if rec is None:
            return None
        hello = rec.hello
        speed = math.hypot(*hello.velocity)
        if p.sender_circle is not None and prev_hop != p.origin_id:
            # The circle it flies if it becomes a relay, joined on its tangent.
            centre, radius = p.sender_circle
            return (centre, tangent_reach_m(radius, speed, self.relay))
        if hello.loiter_centre is not None and hello.loiter_radius_m > 0.0:
            centre, radius = hello.loiter_centre, hello.loiter_radius_m
        elif prev_hop == p.origin_id:
            # The source has just found its target and circles it (its Hello may not say so
            # yet), about where it is: the centre of its cell, at most 71 m off, less margin.
            centre = p.sender_position
            radius = self.relay.source_radius_m
        else:
            centre = p.sender_position
            radius = steady_radius_m(speed, self.relay, self.params.grid.cell_m)
        return (centre, loiter_reach_m(radius, speed, self.relay))

    def _loiter_link_circle(
        self, now: float, prev_hop: int, p: Rreq, own: OwnState
    ) -> RelayCircle | None:
        """The circle this node would fly for which the link the copy came on survives
        loitering, or None (the copy is dropped)."""
        theirs = self._prev_circle(now, prev_hop, p)
        if theirs is None:
            self.counters["rreq_unknown_prev_hop"] += 1
            return None
        limit = self.params.radio_range_m - self.relay.link_margin_m
        for mine in self._own_circles(own, theirs[0]):
            if link_survives_loiter(mine.centre, mine.reach_m, theirs[0], theirs[1], limit):
                return mine
        self.counters["rreq_loiter_link"] += 1
        return None

    def _on_rreq(self, now: float, sender: int | None, p: Rreq) -> None:
        prev_hop = self._rreq_prev_hop(sender, p)
        if prev_hop is None:
            return
        own = self.node.own_state()
        if own is not None:
            if not self.node.is_bs and own.energy_pct <= self.params.cost.en_th_pct:
                self.counters["rreq_low_energy"] += 1
                return
            circle = self._loiter_link_circle(now, prev_hop, p, own)
            if circle is None:
                return
            # Read back by _extended_rreq if AODV forwards this copy.
            self._forwarding = circle
        try:
            super()._on_rreq(now, sender, p)
        finally:
            self._forwarding = None

    def _extended_rreq(
        self, now: float, p: Rreq, own: OwnState, arrival_llt_s: float | None
    ) -> Rreq | None:
        copy = super()._extended_rreq(now, p, own, arrival_llt_s)
        circle = self._forwarding
        if copy is None or circle is None:
            return copy
        # The copy forwarded is the one the route's links will have been tested from: its
        # circle is the one this node flies if the route comes back through it.
        self._remember_rreq_circle(now, (p.origin_id, p.rreq_id), circle)
        if not circle.tangent:
            return copy
        return dataclasses.replace(copy, sender_circle=(circle.centre, circle.radius_m))

    def _remember_rreq_circle(self, now: float, key: tuple[int, int], circle: RelayCircle) -> None:
        circles = self._rreq_circles
        horizon = now - self.params.rreq_cache_s
        while circles:
            oldest = next(iter(circles))
            if circles[oldest][1] > horizon:
                break
            del circles[oldest]
        circles.setdefault(key, (circle, now))

    # --- taking and keeping the role ------------------------------------------------------------

    def _entry_installed(self, now: float, entry: RouteEntry, old: RouteEntry | None) -> None:
        super()._entry_installed(now, entry, old)
        if not entry.is_relay_hop or entry.next_hop is None or entry.prev_hop is None:
            return
        own = self.node.own_state()
        if own is None:
            self.counters["relay_without_telemetry"] += 1
            return
        if self._circle is None:
            # The circle its link test used (a target UAV on another flow's route keeps the
            # one it circles, which that test used; the agent keeps its own role).
            remembered = self._rreq_circles.get((entry.flow_id, entry.route_id))
            self._circle = (
                remembered[0] if remembered is not None else self._own_circles(own, own.position)[0]
            )
        role = self._roles.get(entry.flow_id)
        if role is None:
            self._roles[entry.flow_id] = RelayRole(entry.prev_hop, entry.next_hop, now)
            c = self._circle
            self._record(
                now,
                "relay_on",
                {
                    "flow": entry.flow_id,
                    "point": [c.centre[0], c.centre[1]],
                    "radius": c.radius_m,
                    "clockwise": c.clockwise,
                },
            )
        else:  # a new route of the flow through this node: same role, maybe new neighbours
            role.prev_hop, role.next_hop, role.last_traffic_s = entry.prev_hop, entry.next_hop, now
        if self._next_check == math.inf:
            self._next_check = now + self.relay.check_period_s

    def on_data(self, now: float, flow_id: int, sender: int) -> None:
        super().on_data(now, flow_id, sender)
        role = self._roles.get(flow_id)
        if role is not None:
            role.last_traffic_s = now

    def _extra_deadline(self) -> float:
        return min(super()._extra_deadline(), self._next_check)

    def _handle_extra_timers(self, now: float) -> None:
        super()._handle_extra_timers(now)
        if self._next_check > now + TIME_EPS_S:
            return
        self._check_roles(now)
        self._next_check = now + self.relay.check_period_s if self._roles else math.inf

    def _check_roles(self, now: float) -> None:
        own = self.node.own_state()
        if own is not None and own.energy_pct <= self.params.cost.en_th_pct:
            self._leave_for_energy(now)
            return
        neighbours = self.node.neighbours
        for flow_id in sorted(self._roles):
            role = self._roles[flow_id]
            lost = any(
                hop != self.bs and neighbours.get(hop, now) is None
                for hop in (role.prev_hop, role.next_hop)
            )
            if lost:
                self._release(now, flow_id, "relay_lost")
            elif now - role.last_traffic_s >= self.relay.hold_s - TIME_EPS_S:
                self._release(now, flow_id, "idle")

    def _leave_for_energy(self, now: float) -> None:
        """Low energy: leave every role and tell each flow's upstream (RERR, energy flag)."""
        upstream: dict[int, list[FlowError]] = {}
        for flow_id in sorted(self._roles):
            entry = self.table.get(flow_id, now)
            if entry is not None and entry.prev_hop is not None:
                upstream.setdefault(entry.prev_hop, []).append(
                    FlowError(flow_id, entry.route_id, energy=True)
                )
                self._remove(now, flow_id, "energy")
            self._release(now, flow_id, "energy")
        for hop in sorted(upstream):
            for rerr in make_rerrs(self.me, upstream[hop]):
                self._send(rerr, hop)

    def _release(self, now: float, flow_id: int, reason: str) -> None:
        del self._roles[flow_id]
        assert self._circle is not None  # held while any role is
        centre = self._circle.centre
        self._record(
            now, "relay_off", {"flow": flow_id, "point": [centre[0], centre[1]], "reason": reason}
        )
        if not self._roles:
            self._circle = None
