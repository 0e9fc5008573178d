"""Pipe routing (paper, "Pipe Routing Scheme"): directed discovery, multi-metric route
choice, the pipe around the active route, proactive switching, energy awareness.

Discovery:

* A UAV rebroadcasts an RREQ copy only if it is less than ``rreq_distance_slack_m``
  (250 m) farther from the BS (``params.bs_position``) than the node it heard the copy from
  (``Rreq.sender_position``; slack 0 is the strictly-closer rule), the link the copy
  arrived on has ``LLT > TTL`` (computed from the copy's sender position and the sender's
  Hello velocity; a sender missing from the neighbour table is not forwarded), and its own
  energy is ``> En_th``. A node without telemetry forwards nothing. The slack
  (``algorithms.md``, revised 2026-12-18: the strictly-closer rule refused a quarter of the
  time a path existed) lets a copy go round a gap in the swarm that no strictly closer node
  bridges; paths never repeat a node and each node forwards at most ``rreq_copies``
  copies, so the looser rule cannot loop or storm; ``net_diameter_hops`` bounds the length.
* Several copies must reach the BS, so suppression is per path: a node forwards each copy
  whose path it has not forwarded yet, at most ``rreq_copies`` (3) per (origin, rreq id);
  copies it refuses do not count. Each forwarder adds its IL to IL_R and takes the min of
  RLT_R with the arrival link's LLT and of En_R with its energy.
* The BS answers every distinct copy (path) arriving within ``bs_answer_window_s`` of the
  first (inclusive), each RREP carrying HC, IL_R, RLT_R, En_R and the route (BS included:
  the last link's LLT, the BS's IL and energy); RREPs are source-routed back along their
  route.
* The source collects RREPs for ``rrep_window_s`` after the first (COLLECTING), then picks
  with :func:`~uav_agent.routing.metrics.select_route` (eqs. 2-4, ``hc_slack``) and
  records ``rrep_choice`` with every candidate's cost (None for a candidate outside X or
  beyond ``HC_min + hc_slack``). Decision: if no candidate is admissible, it takes the
  shortest anyway (ties: longest RLT_R, then highest En_R, then lowest ids), with ``cost``
  None; a route must be usable. A RouteSetup (``setup_id`` increasing per flow) then
  installs flow -> next hop at every route node, the BS included.

Maintenance:

* The BS sends a Notify_Source for each flow it holds a route for, every
  ``notify_period_s`` from when the RouteSetup reached it (decision: one period, not at
  once), along the reversed route; each route node adds its region
  (:func:`~uav_agent.routing.neighbourhood.pipe_region`: 1-hop links and its neighbours'
  per-neighbour lists, the 2-hop region), the BS starting with its own.
* On each Notify_Source for its active route, the source builds the pipe graph (its own
  fresh region added; LLTs aged since the send time) and re-checks the route: if it fails
  eq. 2 (reason ``lifetime``) or eq. 3 (``energy``), or the pruned pipe holds a shorter
  route (``shorter``), it searches every route of the pruned pipe with ``HC <= HC_min +
  hc_slack`` and, if the least-cost one differs, switches (``route_switch``, a new
  RouteSetup; not a break). When the pipe holds no admissible route, a new discovery
  starts while the route keeps carrying the flow (make before break, ``algorithms.md``,
  "Route maintenance"): ``rediscovery`` {flow, route, reason} is recorded, the flow goes to
  REDISCOVERING (then RECOLLECTING); when the window closes, the chosen route replaces the
  old one as a ``route_switch`` reason ``rediscovery`` (nothing recorded if it is the
  same route). A link break or RERR on the old route meanwhile records ``route_break`` and
  the discovery runs on without a route; a rediscovery given up (``discovery_failed``)
  leaves the flow ACTIVE on its route, and the next Notify_Source re-check starts another
  if it still fails. A route that was already inadmissible when chosen (the fallback
  above) is kept until it breaks, so that a pipe with nothing better does not trigger a
  discovery every period.
* A link break at the source's next hop (``link``) or a RERR (``rerr``, or ``energy``
  from a node leaving) records ``route_break``; the source then first tries a route in its
  last known pipe without the broken link (or the leaving node): found, it is set up and
  recorded as ``route_up`` how ``repair`` (no discovery); otherwise a new discovery.
* No Notify_Source for ``route_timeout_s`` (the BS lost the flow's data): ``route_break``
  reason ``timeout`` and a new discovery.
* Energy: a route node whose energy is ``<= En_th`` leaves: a RERR flagged energy
  (:mod:`.rerr`) to its upstream node for every flow it carries, its entries dropped. It
  checks on a maintenance tick every ``active_link_window_s`` (the Hello period) while it
  carries a flow, and whenever a flow's traffic passes it; it refuses RouteSetups (answering
  with the same RERR) while low. A node with unknown energy (no telemetry) keeps its routes
  but takes no new one. The eq. 3 check on Notify_Source switches routes before that.
* Per-neighbour lists: sent by nodes on or next to an active route (see
  :mod:`.neighbourhood`).

State table: :data:`~uav_agent.routing.flow.PIPE_TRANSITIONS`::

    IDLE         START / BACKOFF_END  -> start_discovery     -> DISCOVERING
    DISCOVERING  RREP                 -> collect_first       -> COLLECTING
    DISCOVERING  TIMEOUT              -> retry_discovery     -> DISCOVERING (GIVE_UP when out)
    DISCOVERING  GIVE_UP              -> fail_discovery      -> IDLE
    COLLECTING   RREP                 -> collect_rrep        -> COLLECTING
    COLLECTING   WINDOW_END           -> choose_route        -> ACTIVE
    ACTIVE       NOTIFY               -> recheck_route       -> ACTIVE (NO_ROUTE if none)
    ACTIVE       LINK_BREAK / RERR    -> break_and_repair    -> ACTIVE (NO_ROUTE if none)
    ACTIVE       NOTIFY_TIMEOUT       -> break_and_discover  -> DISCOVERING
    ACTIVE       NO_ROUTE             -> start_discovery     -> DISCOVERING
    ACTIVE       REDISCOVER           -> start_rediscovery   -> REDISCOVERING (route kept)
    REDISCOVERING  RREP / TIMEOUT / GIVE_UP  as DISCOVERING, into RECOLLECTING / ACTIVE
    RECOLLECTING   RREP / WINDOW_END         as COLLECTING (the window's pick: a switch)
    RE*            NOTIFY             -> keep_notify         (the pipe a repair searches)
    RE*            LINK_BREAK / RERR  -> drop_route          -> DISCOVERING / COLLECTING
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from typing import ClassVar

import numpy as np

from uav_agent.mesh.hello import NeighbourEntry
from uav_agent.mesh.routing_packets import NotifySource, RouteSetup, Rrep, Rreq
from uav_agent.routing.base import ROUTED_STATES, NodeView, RoutingParams
from uav_agent.routing.flow import (
    PIPE_TRANSITIONS,
    REPAIR_CUT_HOLD_S,
    Action,
    FlowEvent,
    SourceFlow,
    Transitions,
    Trigger,
)
from uav_agent.routing.metrics import (
    CandidateRoute,
    meets_energy,
    meets_lifetime,
    select_route,
)
from uav_agent.routing.neighbourhood import (
    arrival_llt,
    distance,
    neighbour_entries,
    next_to_active,
    pipe_region,
)
from uav_agent.routing.pipe_graph import (
    PipeSnapshot,
    best_route,
    extend_notify,
    route_metrics_in,
    shortest_hops,
)
from uav_agent.routing.reactive import TIME_EPS_S, ActionFn, ReactiveRouting, route_ok
from uav_agent.routing.rerr import ROUTE_ID_MASK, FlowError, make_rerrs
from uav_agent.routing.table import RouteEntry

_log = logging.getLogger(__name__)


def _pipe_ids(notify: NotifySource) -> tuple[int, ...]:
    """The pipe a Notify_Source draws: its route and the nodes it lists, ascending."""
    return tuple(sorted({n.node_id for n in notify.nodes} | set(notify.route)))


def _fallback_key(c: CandidateRoute) -> tuple[int, float, float, tuple[int, ...]]:
    m = c.metrics
    return (m.hop_count, -m.rlt_s, -m.en_pct, c.nodes)


class PipeRouting(ReactiveRouting):
    """Pipe routing at one node (the BS included); ConCov-Pipe is this class too."""

    TRANSITIONS: ClassVar[Transitions] = PIPE_TRANSITIONS

    def __init__(self, node: NodeView, params: RoutingParams, rng: np.random.Generator) -> None:
        super().__init__(node, params, rng)
        self._notify_at: dict[int, float] = {}
        """BS: flow -> when its next Notify_Source is due."""
        self._tick_at = math.inf
        """Next maintenance tick (energy, masks) while this node carries a flow."""

    def _action_handlers(self) -> Mapping[Action, ActionFn]:
        return {
            **super()._action_handlers(),
            Action.COLLECT_FIRST: self._collect_first,
            Action.COLLECT_RREP: self._collect_rrep,
            Action.CHOOSE_ROUTE: self._choose_route,
            Action.RECHECK_ROUTE: self._recheck_route,
            Action.BREAK_AND_REPAIR: self._break_and_repair,
            Action.START_REDISCOVERY: self._start_rediscovery,
            Action.FAIL_REDISCOVERY: self._fail_rediscovery,
            Action.KEEP_NOTIFY: self._keep_notify,
            Action.DROP_ROUTE: self._drop_route,
        }

    def _active_deadline(self, now: float) -> float:
        return now + self.params.route_timeout_s

    # --- Hello contents ----------------------------------------------------------------------

    def neighbour_list(self, now: float) -> Sequence[NeighbourEntry]:
        if self.on_route(now) or next_to_active(self.node, now):
            return neighbour_entries(self.node, now, self.params)
        return ()

    # --- discovery: RREQ, RREP ---------------------------------------------------------------

    def _on_rreq(self, now: float, sender: int | None, p: Rreq) -> None:
        prev_hop = self._rreq_prev_hop(sender, p)
        if prev_hop is None:
            return
        if self.node.is_bs:
            self._bs_rreq(now, prev_hop, p)
            return
        seen, _ = self.rreq_cache.get_or_add(p.origin_id, p.rreq_id, now)
        if p.path in seen.paths:
            self.counters["rreq_duplicate"] += 1
            return
        if len(seen.paths) >= self.params.rreq_copies:
            self.counters["rreq_copy_cap"] += 1
            return
        own = self.node.own_state()
        if own is None:
            self.counters["rreq_without_telemetry"] += 1
            return
        if self._own_energy(own) <= self.params.cost.en_th_pct:
            self.counters["rreq_low_energy"] += 1
            return
        bs_pos = self.params.bs_position
        slack = self.params.rreq_distance_slack_m
        if distance(own.position, bs_pos) >= distance(p.sender_position, bs_pos) + slack:
            self.counters["rreq_not_closer"] += 1
            return
        rec = self.node.neighbours.get(prev_hop, now)
        if rec is None:
            self.counters["rreq_unknown_sender"] += 1
            return
        llt = arrival_llt(own, p.sender_position, rec, self.params)
        if llt <= self.params.cost.ttl_s:
            self.counters["rreq_short_link"] += 1
            return
        forwarded = self._extended_rreq(now, p, own, llt)
        if forwarded is not None:
            seen.paths.add(p.path)
            self._send(forwarded, None)

    def _bs_rreq(self, now: float, prev_hop: int, p: Rreq) -> None:
        seen, new = self.rreq_cache.get_or_add(p.origin_id, p.rreq_id, now)
        if not new and now > seen.first_seen_s + self.params.bs_answer_window_s:
            self.counters["rreq_late"] += 1
            return
        if p.path in seen.paths:
            self.counters["rreq_duplicate"] += 1
            return
        seen.paths.add(p.path)
        own = self.node.own_state()
        rec = self.node.neighbours.get(prev_hop, now)
        llt = None
        if own is not None and rec is not None:
            llt = arrival_llt(own, p.sender_position, rec, self.params)
        self._answer_rreq(now, prev_hop, p, llt)

    def _on_rrep(self, now: float, sender: int | None, p: Rrep) -> None:
        route = p.route
        if not route_ok(route, p.source_id, self.bs) or p.destination_id != self.bs:
            self.counters["rrep_invalid"] += 1
            return
        if p.source_id == self.me:
            self._source_rrep(now, sender, p)
            return
        if self.me not in route[1:-1]:
            self.counters["rrep_not_on_route"] += 1
            return
        i = route.index(self.me)
        if sender is not None and sender != route[i + 1]:
            self.counters["rrep_invalid"] += 1
            return
        self._send(p, route[i - 1])  # source-routed: back along its own route

    # --- source actions ------------------------------------------------------------------------

    def _collect_first(self, now: float, flow: SourceFlow, trigger: Trigger) -> None:
        flow.candidates = {}
        self._collect_rrep(now, flow, trigger)
        flow.deadline_s = now + self.params.rrep_window_s

    def _collect_rrep(self, now: float, flow: SourceFlow, trigger: Trigger) -> None:
        assert trigger.candidate is not None  # the RREP handler always sets it
        flow.candidates.setdefault(trigger.candidate.nodes, trigger.candidate)

    def _choose_route(self, now: float, flow: SourceFlow, trigger: Trigger) -> None:
        candidates = list(flow.candidates.values())
        if not candidates:  # cannot happen (COLLECTING starts with one); be safe anyway
            self._fire(now, flow, FlowEvent.NO_ROUTE)
            return
        chosen, costs = select_route(candidates, self.params.cost)
        admissible = chosen is not None
        if chosen is None:
            chosen = min(candidates, key=_fallback_key)
        self._record(
            now,
            "rrep_choice",
            {
                "flow": flow.flow_id,
                "chosen": list(chosen.nodes),
                "cost": costs.get(chosen.nodes),
                "candidates": [
                    {"route": list(c.nodes), "cost": costs.get(c.nodes)} for c in candidates
                ],
            },
        )
        if flow.route is not None:  # make before break: the old route carried the flow
            flow.candidates = {}
            flow.deadline_s = self._active_deadline(now)
            if chosen.nodes == flow.route:
                flow.admissible = admissible
                return
            self._forget_pipe(now, flow)
            self._switch(now, flow, chosen.nodes, "rediscovery", admissible)
            return
        self._forget_pipe(now, flow)  # a new pipe forms around the new route
        self._set_up(now, flow, chosen.nodes, "discovery", admissible)

    def _next_setup_id(self, flow: SourceFlow) -> int:
        setup_id = flow.next_setup_id
        flow.next_setup_id = setup_id % ROUTE_ID_MASK + 1  # 31 bits travel in a RERR
        return setup_id

    def _set_up(
        self, now: float, flow: SourceFlow, route: tuple[int, ...], how: str, admissible: bool
    ) -> None:
        setup_id = self._next_setup_id(flow)
        self._activate(now, flow, route, setup_id, how, admissible)
        self._send(RouteSetup(flow.flow_id, self.me, setup_id, route), route[1])

    def _switch(
        self,
        now: float,
        flow: SourceFlow,
        route: tuple[int, ...],
        reason: str,
        admissible: bool = True,
    ) -> None:
        old = flow.route or ()
        setup_id = self._next_setup_id(flow)
        flow.route = route
        flow.route_id = setup_id
        flow.admissible = admissible
        self._record(
            now,
            "route_switch",
            {"flow": flow.flow_id, "old": list(old), "new": list(route), "reason": reason},
        )
        self._send(RouteSetup(flow.flow_id, self.me, setup_id, route), route[1])
        self._route_changed(now)

    def pipe_nodes(self, flow_id: int) -> tuple[int, ...]:
        """The pipe of the source's flow as its last Notify_Source drew it (ids, ascending;
        empty before the first). For displays and the engine's map snapshot."""
        flow = self.sources.get(flow_id)
        if flow is None or flow.notify is None:
            return ()
        return _pipe_ids(flow.notify)

    def _take_notify(self, now: float, flow: SourceFlow, notify: NotifySource) -> None:
        """Keep ``notify`` as the flow's pipe; a ``pipe`` record when its node set changed
        (a ground station that sees only the records draws the pipe from them)."""
        flow.notify = notify
        pipe = _pipe_ids(notify)
        if pipe != flow.pipe_recorded:
            flow.pipe_recorded = pipe
            self._record(now, "pipe", {"flow": flow.flow_id, "pipe": list(pipe)})

    def _forget_pipe(self, now: float, flow: SourceFlow) -> None:
        """No pipe until the new route's first Notify_Source (an empty ``pipe`` record)."""
        flow.notify = None
        if flow.pipe_recorded:
            flow.pipe_recorded = ()
            self._record(now, "pipe", {"flow": flow.flow_id, "pipe": []})

    def _snapshot(self, now: float, notify: NotifySource) -> PipeSnapshot:
        nodes, links = pipe_region(self.node, now, self.params, self.interfering_links(now))
        return PipeSnapshot.from_notify(notify, now, self.me, nodes, links)

    def _recheck_route(self, now: float, flow: SourceFlow, trigger: Trigger) -> None:
        assert trigger.notify is not None and flow.route is not None
        cost = self.params.cost
        self._take_notify(now, flow, trigger.notify)
        flow.deadline_s = self._active_deadline(now)
        pipe = self._snapshot(now, trigger.notify)
        route = flow.route
        metrics = route_metrics_in(pipe.graph(now), route)
        admissible = pipe.graph(now, cost)
        reason: str | None = None
        if not meets_lifetime(metrics, cost):
            reason = "lifetime"
        elif not meets_energy(metrics, cost):
            reason = "energy"
        else:
            hops = shortest_hops(admissible, self.me, self.bs)
            if hops is not None and hops < metrics.hop_count:
                reason = "shorter"
        if reason is None:
            flow.admissible = True
            return
        chosen, _ = best_route(admissible, self.me, self.bs, cost, self.params.max_pipe_routes)
        if chosen is None:
            if flow.admissible:
                # Make before break: discover anew, the route carrying the flow meanwhile.
                self._fire(now, flow, FlowEvent.REDISCOVER, Trigger(reason=reason))
            return
        if chosen.nodes != route:
            self._switch(now, flow, chosen.nodes, reason)
        else:
            flow.admissible = True

    def _start_rediscovery(self, now: float, flow: SourceFlow, trigger: Trigger) -> None:
        details = {"flow": flow.flow_id, "route": list(flow.route or ()), "reason": trigger.reason}
        self._record(now, "rediscovery", details)
        self._begin_discovery(now, flow)

    def _fail_rediscovery(self, now: float, flow: SourceFlow, trigger: Trigger) -> None:
        self._record(now, "discovery_failed", {"flow": flow.flow_id})
        flow.deadline_s = self._active_deadline(now)

    def _keep_notify(self, now: float, flow: SourceFlow, trigger: Trigger) -> None:
        assert trigger.notify is not None
        self._take_notify(now, flow, trigger.notify)  # the freshest pipe, should it break

    def _drop_route(self, now: float, flow: SourceFlow, trigger: Trigger) -> None:
        # The old route failed a unicast: gone. The running discovery (or RREP window)
        # goes on, with its deadline, and brings the next route.
        self._record_break(now, flow, trigger.reason or "link")
        self._route_changed(now)

    def _break_and_repair(self, now: float, flow: SourceFlow, trigger: Trigger) -> None:
        self._record_break(now, flow, trigger.reason or "link")
        cut_links, cut_nodes = trigger.cut_links, trigger.cut_nodes
        if now - flow.repair_cut_s <= REPAIR_CUT_HOLD_S:
            cut_links |= flow.repair_cut_links
            cut_nodes |= flow.repair_cut_nodes
        flow.repair_cut_s, flow.repair_cut_links, flow.repair_cut_nodes = now, cut_links, cut_nodes
        if flow.notify is not None:
            pipe = self._snapshot(now, flow.notify)
            graph = pipe.graph(
                now,
                self.params.cost,
                without_nodes=cut_nodes,
                without_links=cut_links,
            )
            chosen, _ = best_route(
                graph, self.me, self.bs, self.params.cost, self.params.max_pipe_routes
            )
            if chosen is not None:
                self._set_up(now, flow, chosen.nodes, "repair", admissible=True)
                return
        self._fire(now, flow, FlowEvent.NO_ROUTE)

    # --- RouteSetup, Notify_Source -------------------------------------------------------------

    def _on_route_setup(self, now: float, sender: int | None, p: RouteSetup) -> None:
        route = p.route
        if not route_ok(route, p.source_id, self.bs) or p.flow_id != p.source_id:
            self.counters["route_setup_invalid"] += 1
            return
        if self.me not in route[1:]:
            self.counters["route_setup_not_on_route"] += 1
            return
        i = route.index(self.me)
        prev_hop = route[i - 1]
        if sender is not None and sender != prev_hop:
            self.counters["route_setup_invalid"] += 1
            return
        old = self.table.get(p.flow_id, now)
        if old is not None and old.route_id > p.setup_id:
            self.counters["route_setup_stale"] += 1
            return
        if self.node.is_bs:
            self._install(now, p.flow_id, None, prev_hop, route, p.setup_id)
            self._notify_at.setdefault(p.flow_id, now + self.params.notify_period_s)
            return
        own = self.node.own_state()
        if own is None or self._own_energy(own) <= self.params.cost.en_th_pct:
            self.counters["route_setup_refused"] += 1
            for rerr in make_rerrs(self.me, [FlowError(p.flow_id, p.setup_id, energy=True)]):
                self._send(rerr, prev_hop)
            return
        self._install(now, p.flow_id, route[i + 1], prev_hop, route, p.setup_id)
        self._send(p, route[i + 1])

    def _on_notify(self, now: float, sender: int | None, p: NotifySource) -> None:
        route = p.route
        if not route_ok(route, p.source_id, self.bs) or p.bs_id != self.bs:
            self.counters["notify_invalid"] += 1
            return
        if p.source_id == self.me:
            flow = self.sources.get(p.source_id)
            if flow is None or (flow.state in ROUTED_STATES and flow.route != route):
                self.counters["notify_stale"] += 1
                return
            if sender is not None and sender != route[1]:
                self.counters["notify_invalid"] += 1
                return
            self._fire(now, flow, FlowEvent.NOTIFY, Trigger(notify=p))
            return
        if self.me not in route[1:-1]:
            self.counters["notify_not_on_route"] += 1
            return
        i = route.index(self.me)
        if sender is not None and sender != route[i + 1]:
            self.counters["notify_invalid"] += 1
            return
        if self.table.refresh(p.source_id, now):
            self._after_traffic(now)
        nodes, links = pipe_region(self.node, now, self.params, self.interfering_links(now))
        self._send(extend_notify(p, self.me, nodes, links), route[i - 1])

    def _send_notify(self, now: float, entry: RouteEntry) -> None:
        assert entry.prev_hop is not None
        empty = NotifySource(
            bs_id=self.me,
            source_id=entry.flow_id,
            send_time_s=max(0.0, now),
            route=entry.route,
            nodes=(),
            links=(),
        )
        nodes, links = pipe_region(self.node, now, self.params, self.interfering_links(now))
        self._send(extend_notify(empty, self.me, nodes, links), entry.prev_hop)

    # --- timers, energy ----------------------------------------------------------------------

    def _carrying(self, now: float) -> bool:
        """Whether this UAV carries a flow (as source with a route, or as a hop)."""
        if self.node.is_bs:
            return False
        if any(f.state in ROUTED_STATES for f in self.sources.values()):
            return True
        return any(e.is_relay_hop for e in self.table.live(now))

    def _route_changed(self, now: float) -> None:
        if self._tick_at == math.inf and self._carrying(now):
            self._tick_at = now + self.params.active_link_window_s

    def _extra_deadline(self) -> float:
        return min(self._tick_at, min(self._notify_at.values(), default=math.inf))

    def _handle_extra_timers(self, now: float) -> None:
        period = self.params.notify_period_s
        for flow_id in sorted(self._notify_at):
            due = self._notify_at[flow_id]
            if due > now + TIME_EPS_S:
                continue
            entry = self.table.get(flow_id, now)
            if entry is None or entry.prev_hop is None or not entry.route:
                del self._notify_at[flow_id]  # the BS no longer hears the flow
                continue
            self._send_notify(now, entry)
            # Keep the phase; a late call sends one Notify_Source, not a burst.
            late = due + period <= now + TIME_EPS_S
            self._notify_at[flow_id] = now + period if late else due + period
        if self._tick_at <= now + TIME_EPS_S:
            self._tick_at = math.inf
            self._tick(now)
            if self._carrying(now):
                self._tick_at = now + self.params.active_link_window_s

    def _tick(self, now: float) -> None:
        """Maintenance every Hello period while carrying a flow."""
        self._check_energy(now)

    def _after_traffic(self, now: float) -> None:
        self._check_energy(now)

    def _check_energy(self, now: float) -> None:
        """Leave every route this node relays if its energy is at or below En_th."""
        if self.node.is_bs:
            return
        own = self.node.own_state()
        if own is None or self._own_energy(own) > self.params.cost.en_th_pct:
            return
        upstream: dict[int, list[FlowError]] = {}
        for entry in self.table.live(now):
            if entry.prev_hop is None or not entry.is_relay_hop:
                continue
            upstream.setdefault(entry.prev_hop, []).append(
                FlowError(entry.flow_id, entry.route_id, energy=True)
            )
            self._remove(now, entry.flow_id, "energy")
        for hop in sorted(upstream):
            _log.info("node %d: energy at En_th, leaving flows %s", self.me, upstream[hop])
            for rerr in make_rerrs(self.me, upstream[hop]):
                self._send(rerr, hop)
