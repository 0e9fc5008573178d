"""The coordinator every scheme shares: one node's route table, RREQ cache, source flows,
outputs and timers, and the protocol actions AODV and Pipe have in common.

The breakdown follows ns-3's AODV: packets are codecs (:mod:`uav_agent.mesh.routing_packets`),
the route table (:mod:`.table`), the RREQ-id cache (:mod:`.rreq_cache`), the neighbourhood
(:mod:`.neighbourhood`) and the source's state table (:mod:`.flow`) are separate pieces;
this class only wires them, with handlers named after the protocol's actions
(``_on_rreq``, ``_send_rerr_for_link``). Schemes subclass it (:mod:`.aodv`, :mod:`.pipe`).

Shared decisions (each scheme's module lists its own):

* A source's route does not time out by itself: the source's own data is its traffic, and
  link-layer feedback and RERRs tell it when the route is gone. Other nodes' entries lapse
  after ``route_timeout_s`` without data or control traffic of the flow.
* The BS keeps an entry per flow it receives data (or, under Pipe, a RouteSetup) for; it is
  what makes it "on a route" and, under Pipe, what it sends Notify_Source for.
* A link break (unacknowledged unicast) to a neighbour drops every entry whose next hop it
  is and sends one RERR per upstream neighbour for those flows (RFC 3561 6.11); breaks of
  upstream links are left to the upstream node, which sees them when it next sends data.
* A RERR is acted on only if it comes from the entry's next hop and names the entry's route
  id (:mod:`.rerr`); otherwise it is stale and counted.
* A packet becomes a flow event only when it concerns the flow's current discovery or route
  (an RREP to an RREQ id of the current discovery, a RERR or Notify_Source for the active
  route, a link break to the next hop); other copies are stale and counted in
  :attr:`ReactiveRouting.counters`. In a state with no route, RERRs and link breaks still
  go to the table, which ignores them (and counts them).
* Packets that fail validation (path not starting at the origin, repeated ids, a route
  that does not end at the BS, ...) are dropped and counted, never raised on.
* ``flow_started`` is the node's record (it starts the CBR source, then ``start_flow``);
  the routing does not repeat it.
* A deadline within :data:`TIME_EPS_S` after ``now`` is handled as due.
* Discovery timing is RFC 3561's (6.3): an RREP is awaited ``NET_TRAVERSAL_TIME x
  2^attempt`` after attempt ``attempt`` (1.2, 2.4, 4.8 s with the defaults), a discovery
  is given up after ``rreq_retries`` retries, and a new one starts after
  ``discovery_holdoff_s`` (0: at once). An RREQ travels at most ``net_diameter_hops`` hops.
* A source has a route in every state of
  :data:`~uav_agent.routing.base.ROUTED_STATES` (ACTIVE, and Pipe's REDISCOVERING and
  RECOLLECTING: make before break); it forwards its data and takes RERRs and link breaks
  for that route in all of them.
* The RREQ a source sends starts with its own IL and energy and RLT = ``llt_cap_s`` (no link
  yet); ``hop_count`` starts at 0 and each forwarder adds 1, so the BS sees
  ``hop_count + 1 = len(path)`` hops. A source without telemetry cannot fill in its
  position: the attempt is recorded but not sent, and the timeout retries it.
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from collections.abc import Callable, Mapping
from typing import Any, ClassVar

import numpy as np

from uav_agent.core.io import Frame, Record
from uav_agent.mesh.packet_types import WireFormatError
from uav_agent.mesh.routing_packets import (
    MAX_IDS,
    ControlPacket,
    NotifySource,
    Rerr,
    RouteSetup,
    Rrep,
    Rreq,
)
from uav_agent.routing.base import (
    ROUTED_STATES,
    FlowState,
    NodeView,
    OwnState,
    RoutingParams,
    RoutingScheme,
)
from uav_agent.routing.flow import (
    AODV_TRANSITIONS,
    TIMER_EVENT,
    Action,
    FlowEvent,
    SourceFlow,
    Transitions,
    Trigger,
)
from uav_agent.routing.metrics import CandidateRoute, RouteMetrics
from uav_agent.routing.neighbourhood import clamp_energy, clamp_llt, interfering_links
from uav_agent.routing.pipe_graph import link_key
from uav_agent.routing.rerr import FlowError, flow_errors, make_rerrs, route_id_of
from uav_agent.routing.rreq_cache import RreqCache
from uav_agent.routing.table import RouteEntry, RouteTable

_log = logging.getLogger(__name__)

U16_MAX = 0xFFFF
U32_MAX = 0xFFFFFFFF
TIME_EPS_S = 1e-9
"""A deadline this close after ``now`` is due: the node calls ``handle_timer`` with that
tolerance (sums of float periods drift by about that much), and a deadline it leaves behind
would be asked for again at once."""
HOP_COUNT_MAX = 254
"""Highest hop count a forwarded RREQ may carry (u8, kept clear of 255)."""

ActionFn = Callable[[float, SourceFlow, Trigger], None]


def route_ok(route: tuple[int, ...], source: int, bs: int) -> bool:
    """A well-formed route: source first, BS last, at least one hop, no repeated id."""
    return (
        len(route) >= 2
        and route[0] == source
        and route[-1] == bs
        and len(set(route)) == len(route)
        and source != bs
    )


class ReactiveRouting(RoutingScheme):
    """Shared machinery; subclasses set :attr:`TRANSITIONS` and the packet handlers."""

    TRANSITIONS: ClassVar[Transitions] = AODV_TRANSITIONS

    def __init__(self, node: NodeView, params: RoutingParams, rng: np.random.Generator) -> None:
        super().__init__(node, params, rng)
        self.table = RouteTable(params.route_timeout_s)
        self.rreq_cache = RreqCache(params.rreq_cache_s)
        self.sources: dict[int, SourceFlow] = {}
        self.ignored_events: Counter[tuple[FlowState, FlowEvent]] = Counter()
        """(state, event) pairs the table has no entry for, summed over flows."""
        self._frames: list[Frame] = []
        self._records: list[Record] = []
        self._actions: dict[Action, ActionFn] = dict(self._action_handlers())
        self._timer: float | None = None
        """:meth:`get_timer`'s value, kept until an input may move a deadline (None: to
        recompute). The node asks for it at every wakeup, and an idle scheme's deadlines
        never move; every deadline (flows, table, the scheme's own) changes only inside
        the inputs (``start_flow``, ``on_packet``, ``on_link_break``, ``on_data``,
        ``handle_timer``), and each of them drops it first."""

    # --- small helpers ----------------------------------------------------------------------

    @property
    def me(self) -> int:
        return self.node.node_id

    @property
    def bs(self) -> int:
        return self.params.bs_id

    def _send(self, packet: ControlPacket, dest: int | None) -> None:
        try:
            data = packet.encode()
        except WireFormatError as exc:  # a value the wire cannot carry: drop, never raise
            self.counters["unencodable"] += 1
            _log.warning("node %d: cannot encode %s: %s", self.me, type(packet).__name__, exc)
            return
        self._frames.append(Frame(data, dest))

    def _record(self, now: float, kind: str, details: dict[str, Any]) -> None:
        self._records.append(Record(now, self.me, kind, details))

    def _own_energy(self, own: OwnState) -> float:
        return clamp_energy(own.energy_pct)

    # --- the state table --------------------------------------------------------------------

    def _action_handlers(self) -> Mapping[Action, ActionFn]:
        return {
            Action.START_DISCOVERY: self._start_discovery,
            Action.RETRY_DISCOVERY: self._retry_discovery,
            Action.FAIL_DISCOVERY: self._fail_discovery,
            Action.ACCEPT_ROUTE: self._accept_route,
            Action.BREAK_AND_DISCOVER: self._break_and_discover,
        }

    def _fire(
        self, now: float, flow: SourceFlow, event: FlowEvent, trigger: Trigger | None = None
    ) -> None:
        key = (flow.state, event)
        transition = self.TRANSITIONS.get(key)
        if transition is None:
            flow.ignored[key] += 1
            self.ignored_events[key] += 1
            _log.debug("node %d flow %d: %s ignored in %s", self.me, flow.flow_id, event, key[0])
            return
        action, next_state = transition
        _log.debug(
            "node %d flow %d: %s --%s--> %s (%s)",
            self.me,
            flow.flow_id,
            flow.state,
            event,
            next_state,
            action,
        )
        flow.state = next_state
        self._actions[action](now, flow, trigger if trigger is not None else Trigger())

    # --- discovery (AODV and Pipe alike) ----------------------------------------------------

    def _start_discovery(self, now: float, flow: SourceFlow, trigger: Trigger) -> None:
        flow.route = None
        self._route_changed(now)
        self._begin_discovery(now, flow)

    def _begin_discovery(self, now: float, flow: SourceFlow) -> None:
        """A new discovery's first RREQ (the flow's route, if any, is left alone)."""
        flow.attempt = 0
        flow.rreq_ids = set()
        flow.candidates = {}
        self._send_rreq(now, flow)
        flow.deadline_s = now + self.params.rrep_wait_s(0)

    def _retry_discovery(self, now: float, flow: SourceFlow, trigger: Trigger) -> None:
        if flow.attempt >= self.params.rreq_retries:
            flow.deadline_s = math.inf
            self._fire(now, flow, FlowEvent.GIVE_UP)
            return
        flow.attempt += 1
        self._send_rreq(now, flow)
        # RFC 3561 6.3 binary exponential backoff: NET_TRAVERSAL_TIME x 2^attempt.
        flow.deadline_s = now + self.params.rrep_wait_s(flow.attempt)

    def _fail_discovery(self, now: float, flow: SourceFlow, trigger: Trigger) -> None:
        self._record(now, "discovery_failed", {"flow": flow.flow_id})
        holdoff = self.params.discovery_holdoff_s
        if holdoff > 0.0:
            flow.deadline_s = now + holdoff
            return
        # RFC 3561 has no hold-off: a source with data to send (a continuous flow always
        # has) starts a new discovery at once, from the first wait again.
        self._fire(now, flow, FlowEvent.BACKOFF_END, trigger)

    def _send_rreq(self, now: float, flow: SourceFlow) -> None:
        rreq_id = flow.next_rreq_id
        flow.next_rreq_id = rreq_id % U32_MAX + 1  # u32 on the wire; 0 is never used
        flow.rreq_ids.add(rreq_id)
        self._record(
            now, "discovery", {"flow": flow.flow_id, "rreq_id": rreq_id, "attempt": flow.attempt}
        )
        own = self.node.own_state()
        if own is None:
            self.counters["rreq_without_telemetry"] += 1
            return
        rreq = Rreq(
            origin_id=flow.flow_id,
            rreq_id=rreq_id,
            destination_id=self.bs,
            hop_count=0,
            sender_position=own.position,
            il_r=self.interfering_links(now),
            rlt_s=clamp_llt(self.params.llt_cap_s),
            energy_pct=self._own_energy(own),
            path=(self.me,),
        )
        self._send(rreq, None)

    # --- route up / break --------------------------------------------------------------------

    def _accept_route(self, now: float, flow: SourceFlow, trigger: Trigger) -> None:
        assert trigger.candidate is not None  # the RREP handler always sets it
        self._activate(now, flow, trigger.candidate.nodes, trigger.route_id, "discovery")

    def _active_deadline(self, now: float) -> float:
        """When an ACTIVE flow's timer event fires (AODV: never)."""
        return math.inf

    def _activate(
        self,
        now: float,
        flow: SourceFlow,
        route: tuple[int, ...],
        route_id: int,
        how: str,
        admissible: bool = True,
    ) -> None:
        flow.route = route
        flow.route_id = route_id
        flow.admissible = admissible
        flow.candidates = {}
        flow.deadline_s = self._active_deadline(now)
        self._record(
            now,
            "route_up",
            {"flow": flow.flow_id, "route": list(route), "hops": len(route) - 1, "how": how},
        )
        self._route_changed(now)

    def _record_break(self, now: float, flow: SourceFlow, reason: str) -> None:
        self._record(
            now,
            "route_break",
            {"flow": flow.flow_id, "route": list(flow.route or ()), "reason": reason},
        )
        flow.route = None

    def _break_and_discover(self, now: float, flow: SourceFlow, trigger: Trigger) -> None:
        self._record_break(now, flow, trigger.reason or "link")
        self._start_discovery(now, flow, trigger)

    # --- hooks for subclasses -----------------------------------------------------------------

    def _route_changed(self, now: float) -> None:
        """The set of routes this node carries (as source or hop) changed."""

    def _entry_installed(self, now: float, entry: RouteEntry, old: RouteEntry | None) -> None:
        """A route entry was set (``old``: the one it replaced)."""
        self._route_changed(now)

    def _entry_removed(self, now: float, entry: RouteEntry, why: str) -> None:
        """A route entry was dropped (``why``: timeout, link, rerr, energy)."""
        self._route_changed(now)

    def _extra_deadline(self) -> float:
        return math.inf

    def _handle_extra_timers(self, now: float) -> None:
        """Scheme-specific deadlines (Notify_Source, maintenance tick)."""

    def _after_traffic(self, now: float) -> None:
        """Data or control of a carried flow went through (Pipe checks its energy)."""

    def _install(
        self,
        now: float,
        flow_id: int,
        next_hop: int | None,
        prev_hop: int | None,
        route: tuple[int, ...],
        route_id: int,
    ) -> RouteEntry:
        entry, old = self.table.install(now, flow_id, next_hop, prev_hop, route, route_id)
        self._entry_installed(now, entry, old)
        return entry

    def _remove(self, now: float, flow_id: int, why: str) -> None:
        entry = self.table.remove(flow_id)
        if entry is not None:
            self._entry_removed(now, entry, why)

    # --- RREQ helpers shared by the schemes ----------------------------------------------------

    def _rreq_prev_hop(self, sender: int | None, p: Rreq) -> int | None:
        """The validated previous hop of an RREQ copy, or None to drop it."""
        path = p.path
        if p.origin_id == self.me or self.me in path:
            self.counters["rreq_echo"] += 1  # a copy of a request we sent or forwarded
            return None
        if (
            not path
            or path[0] != p.origin_id
            or p.destination_id != self.bs
            or len(set(path)) != len(path)
            or (sender is not None and sender != path[-1])
        ):
            self.counters["rreq_invalid"] += 1
            return None
        return path[-1]

    def _extended_rreq(
        self, now: float, p: Rreq, own: OwnState, arrival_llt_s: float | None
    ) -> Rreq | None:
        """The copy this node rebroadcasts (metrics accumulated, itself appended)."""
        # RFC 3561: an RREQ travels at most NET_DIAMETER hops; the route it would give
        # (this node appended, then the BS) has len(path) + 1 hops.
        too_long = len(p.path) + 1 > self.params.net_diameter_hops
        if too_long or len(p.path) >= MAX_IDS or p.hop_count >= HOP_COUNT_MAX:
            self.counters["rreq_too_long"] += 1
            return None
        rlt = p.rlt_s if arrival_llt_s is None else min(p.rlt_s, clamp_llt(arrival_llt_s))
        return Rreq(
            origin_id=p.origin_id,
            rreq_id=p.rreq_id,
            destination_id=p.destination_id,
            hop_count=p.hop_count + 1,
            sender_position=own.position,
            il_r=min(p.il_r + self.interfering_links(now), U16_MAX),
            rlt_s=rlt,
            energy_pct=min(p.energy_pct, self._own_energy(own)),
            path=(*p.path, self.me),
        )

    def _answer_rreq(self, now: float, prev_hop: int, p: Rreq, arrival_llt_s: float | None) -> None:
        """The BS's RREP for one RREQ copy: route = path + BS, metrics closed with the last
        link (LLT 0 if the sender is unknown: nothing vouches for the link) and the BS."""
        if len(p.path) >= MAX_IDS:
            self.counters["rreq_too_long"] += 1
            return
        own = self.node.own_state()
        en = p.energy_pct if own is None else min(p.energy_pct, self._own_energy(own))
        rrep = Rrep(
            source_id=p.origin_id,
            rreq_id=p.rreq_id,
            destination_id=self.me,
            hop_count=len(p.path),
            il_r=min(p.il_r + self.interfering_links(now), U16_MAX),
            rlt_s=min(p.rlt_s, clamp_llt(arrival_llt_s or 0.0)),
            energy_pct=en,
            route=(*p.path, self.me),
        )
        self._send(rrep, prev_hop)

    def _rrep_candidate(self, p: Rrep) -> CandidateRoute:
        """The route an RREP offers, with its metrics (HC from the route itself)."""
        metrics = RouteMetrics(
            hop_count=len(p.route) - 1, il=p.il_r, rlt_s=p.rlt_s, en_pct=p.energy_pct
        )
        return CandidateRoute(p.route, metrics)

    def _source_rrep(self, now: float, sender: int | None, p: Rrep) -> None:
        """An RREP reached its source: an RREP event if it answers the current discovery."""
        flow = self.sources.get(p.source_id)
        if flow is None or p.rreq_id not in flow.rreq_ids:
            self.counters["rrep_stale"] += 1
            return
        if sender is not None and sender != p.route[1]:
            self.counters["rrep_invalid"] += 1
            return
        trigger = Trigger(candidate=self._rrep_candidate(p), route_id=p.rreq_id)
        self._fire(now, flow, FlowEvent.RREP, trigger)

    # --- inputs ------------------------------------------------------------------------------

    def start_flow(self, now: float, flow_id: int) -> None:
        self._timer = None
        if self.node.is_bs:
            self.counters["bs_flow_ignored"] += 1
            return
        flow = self.sources.get(flow_id)
        if flow is None:
            flow = self.sources[flow_id] = SourceFlow(flow_id)
        self._fire(now, flow, FlowEvent.START)

    def on_packet(self, now: float, sender: int | None, packet: object) -> None:
        self._timer = None
        if sender == self.me:
            self.counters["own_packet"] += 1
        elif isinstance(packet, Rreq):
            self._on_rreq(now, sender, packet)
        elif isinstance(packet, Rrep):
            self._on_rrep(now, sender, packet)
        elif isinstance(packet, Rerr):
            self._on_rerr(now, sender, packet)
        elif isinstance(packet, RouteSetup):
            self._on_route_setup(now, sender, packet)
        elif isinstance(packet, NotifySource):
            self._on_notify(now, sender, packet)
        else:
            self.counters["unknown_packet"] += 1

    def _on_rreq(self, now: float, sender: int | None, p: Rreq) -> None:
        self.counters["rreq_unhandled"] += 1

    def _on_rrep(self, now: float, sender: int | None, p: Rrep) -> None:
        self.counters["rrep_unhandled"] += 1

    def _on_route_setup(self, now: float, sender: int | None, p: RouteSetup) -> None:
        self.counters["route_setup_unhandled"] += 1

    def _on_notify(self, now: float, sender: int | None, p: NotifySource) -> None:
        self.counters["notify_unhandled"] += 1

    def _rerr_trigger(self, route: tuple[int, ...], reporter: int, energy: bool) -> Trigger:
        """What broke, as far as the source can tell from a RERR."""
        if energy:
            return Trigger(reason="energy", cut_nodes=frozenset({reporter}))
        if reporter in route[:-1]:
            i = route.index(reporter)
            cut = link_key(reporter, route[i + 1])
        else:
            cut = link_key(route[0], route[1])
        return Trigger(reason="rerr", cut_links=frozenset({cut}))

    def _on_rerr(self, now: float, sender: int | None, p: Rerr) -> None:
        if sender is None:  # a RERR must come from the next hop; unknown, it cannot be checked
            self.counters["rerr_without_sender"] += 1
            return
        upstream: dict[int, list[FlowError]] = {}
        for fe in flow_errors(p):
            flow = self.sources.get(fe.flow_id)
            if flow is not None:
                route = flow.route
                if flow.state in ROUTED_STATES:
                    if (
                        route is None
                        or route[1] != sender
                        or route_id_of(flow.route_id) != fe.route_id
                    ):
                        self.counters["rerr_stale"] += 1
                        continue
                    trigger = self._rerr_trigger(route, p.reporter_id, fe.energy)
                else:
                    trigger = Trigger(reason="rerr")
                self._fire(now, flow, FlowEvent.RERR, trigger)
                continue
            entry = self.table.get(fe.flow_id, now)
            if (
                entry is None
                or entry.prev_hop is None
                or entry.next_hop != sender
                or route_id_of(entry.route_id) != fe.route_id
            ):
                self.counters["rerr_stale"] += 1
                continue
            upstream.setdefault(entry.prev_hop, []).append(fe)
            self._remove(now, fe.flow_id, "rerr")
        for hop in sorted(upstream):
            for rerr in make_rerrs(p.reporter_id, upstream[hop]):
                self._send(rerr, hop)

    def on_link_break(self, now: float, neighbour: int) -> None:
        self._timer = None
        for flow_id in sorted(self.sources):
            flow = self.sources[flow_id]
            route = flow.route
            if flow.state not in ROUTED_STATES:
                self._fire(now, flow, FlowEvent.LINK_BREAK, Trigger(reason="link"))
            elif route is not None and route[1] == neighbour:
                cut = frozenset({link_key(self.me, neighbour)})
                self._fire(now, flow, FlowEvent.LINK_BREAK, Trigger(reason="link", cut_links=cut))
        self._send_rerr_for_link(now, neighbour)

    def _send_rerr_for_link(self, now: float, neighbour: int) -> None:
        """RFC 3561 6.11: drop the entries through the lost next hop, tell upstream."""
        upstream: dict[int, list[FlowError]] = {}
        for entry in self.table.via(neighbour, now):
            if entry.prev_hop is None:
                continue
            upstream.setdefault(entry.prev_hop, []).append(
                FlowError(entry.flow_id, entry.route_id, energy=False)
            )
            self._remove(now, entry.flow_id, "link")
        for hop in sorted(upstream):
            for rerr in make_rerrs(self.me, upstream[hop]):
                self._send(rerr, hop)

    def on_data(self, now: float, flow_id: int, sender: int) -> None:
        if flow_id in self.sources:
            return  # our own flow looping back: nothing to refresh
        self._timer = None
        if self.node.is_bs:
            if not self.table.refresh(flow_id, now):
                self._install(now, flow_id, None, sender, (), 0)
            return
        if self.table.refresh(flow_id, now):
            self._after_traffic(now)

    def handle_timer(self, now: float) -> None:
        self._timer = None
        for entry in self.table.pop_expired(now + TIME_EPS_S):
            _log.debug("node %d: entry for flow %d timed out", self.me, entry.flow_id)
            self._entry_removed(now, entry, "timeout")
        for flow_id in sorted(self.sources):
            flow = self.sources[flow_id]
            if flow.deadline_s <= now + TIME_EPS_S:
                flow.deadline_s = math.inf
                self._fire(now, flow, TIMER_EVENT[flow.state], Trigger(reason="timeout"))
        self._handle_extra_timers(now)

    def get_timer(self) -> float:
        timer = self._timer
        if timer is None:
            timer = self._timer = self._next_deadline()
        return timer

    def _next_deadline(self) -> float:
        """The earliest deadline, computed afresh (what :meth:`get_timer` keeps)."""
        flows = min((f.deadline_s for f in self.sources.values()), default=math.inf)
        return min(flows, self.table.next_expiry(), self._extra_deadline())

    # --- queries -----------------------------------------------------------------------------

    def next_hop(self, now: float, flow_id: int) -> int | None:
        flow = self.sources.get(flow_id)
        if flow is not None:
            if flow.state in ROUTED_STATES and flow.route is not None:
                return flow.route[1]
            return None
        if self.node.is_bs:
            return None
        entry = self.table.get(flow_id, now)
        return None if entry is None else entry.next_hop

    def flow_state(self, flow_id: int) -> FlowState:
        flow = self.sources.get(flow_id)
        return FlowState.IDLE if flow is None else flow.state

    def active_route(self, flow_id: int) -> tuple[int, ...] | None:
        flow = self.sources.get(flow_id)
        if flow is None or flow.state not in ROUTED_STATES:
            return None
        return flow.route

    def on_route(self, now: float) -> bool:
        if any(f.state in ROUTED_STATES for f in self.sources.values()):
            return True
        return bool(self.table.live(now))

    def interfering_links(self, now: float) -> int:
        return interfering_links(self.node, now)

    # --- outputs -----------------------------------------------------------------------------

    def frames_to_send(self) -> list[Frame]:
        frames, self._frames = self._frames, []
        return frames

    def records(self) -> list[Record]:
        records, self._records = self._records, []
        return records
