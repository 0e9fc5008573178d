"""AODV, the baseline (RFC 3561 where the paper is silent): flood, first RREP, next hops.

* Discovery: the source broadcasts an RREQ; every node floods the first copy of each
  (origin, rreq id) it hears, suppressing the rest for ``rreq_cache_s``, and records the
  reverse hop (the neighbour the first copy came from). The BS answers only the first copy,
  with an RREP unicast back along the reverse hops; each node forwarding the RREP installs
  its forward entry flow -> the neighbour the RREP came from. The source takes the first
  RREP: the shortest route, in practice.
* Retries (RFC 3561 6.3): ``rreq_retries`` retries, each with a new RREQ id (an RREP to
  any of them answers), the wait for an RREP ``NET_TRAVERSAL_TIME x 2^attempt`` (1.2, 2.4,
  4.8 s); then ``discovery_failed`` and, after ``discovery_holdoff_s`` (default 0: a
  continuous flow always has data to send), a new discovery. An RREQ travels at most
  ``net_diameter_hops`` hops.
* Make before break has nothing to do here: AODV learns of a failing route only from a
  failed unicast (its own or a RERR), when the route is already gone.
* Breaks: a node whose unicast to its next hop goes unacknowledged drops the entries
  through it and sends a RERR upstream; nodes upstream pass it on and drop theirs; the
  source records ``route_break`` (``link`` for its own next hop, ``rerr`` for a RERR) and
  starts a new discovery at once.
* Decisions: no intermediate-node replies, no hello-based local repair, no sequence numbers
  (the only destination is the BS, and route ids in RERRs keep old reports from hurting new
  routes); no ``rrep_choice`` record (AODV does not rank routes); the RREQ still
  accumulates IL, RLT and En (the wire has the fields), though AODV ignores them.

State table: :data:`~uav_agent.routing.flow.AODV_TRANSITIONS`::

    IDLE         START / BACKOFF_END  -> start_discovery     -> DISCOVERING
    DISCOVERING  RREP                 -> accept_route        -> ACTIVE
    DISCOVERING  TIMEOUT              -> retry_discovery     -> DISCOVERING (GIVE_UP when out)
    DISCOVERING  GIVE_UP              -> fail_discovery      -> IDLE
    ACTIVE       LINK_BREAK / RERR    -> break_and_discover  -> DISCOVERING
"""

from __future__ import annotations

import logging
from typing import ClassVar

import numpy as np

from uav_agent.mesh.routing_packets import Rrep, Rreq
from uav_agent.routing.base import NodeView, RoutingParams
from uav_agent.routing.flow import AODV_TRANSITIONS, Transitions
from uav_agent.routing.neighbourhood import arrival_llt
from uav_agent.routing.reactive import ReactiveRouting, route_ok
from uav_agent.routing.table import ReverseRoutes

_log = logging.getLogger(__name__)


class AodvRouting(ReactiveRouting):
    """AODV at one node (the BS included)."""

    TRANSITIONS: ClassVar[Transitions] = AODV_TRANSITIONS

    def __init__(self, node: NodeView, params: RoutingParams, rng: np.random.Generator) -> None:
        super().__init__(node, params, rng)
        self.reverse = ReverseRoutes(params.rreq_cache_s)

    def _on_rreq(self, now: float, sender: int | None, p: Rreq) -> None:
        prev_hop = self._rreq_prev_hop(sender, p)
        if prev_hop is None:
            return
        _, new = self.rreq_cache.get_or_add(p.origin_id, p.rreq_id, now)
        if not new:
            self.counters["rreq_duplicate"] += 1
            return
        own = self.node.own_state()
        rec = self.node.neighbours.get(prev_hop, now)
        llt = None
        if own is not None and rec is not None:
            llt = arrival_llt(own, p.sender_position, rec, self.params)
        if self.node.is_bs:
            self._answer_rreq(now, prev_hop, p, llt)
            return
        if own is None:
            self.counters["rreq_without_telemetry"] += 1
            return
        self.reverse.set(p.origin_id, prev_hop, now)
        forwarded = self._extended_rreq(now, p, own, llt)
        if forwarded is not None:
            self._send(forwarded, None)

    def _on_rrep(self, now: float, sender: int | None, p: Rrep) -> None:
        if not route_ok(p.route, p.source_id, self.bs) or p.destination_id != self.bs:
            self.counters["rrep_invalid"] += 1
            return
        if p.source_id == self.me:
            self._source_rrep(now, sender, p)
            return
        if self.node.is_bs:
            self.counters["rrep_invalid"] += 1
            return
        reverse = self.reverse.get(p.source_id, now)
        if reverse is None:
            self.counters["rrep_no_reverse"] += 1
            return
        next_hop = sender
        if next_hop is None:
            if self.me not in p.route[:-1]:
                self.counters["rrep_invalid"] += 1
                return
            next_hop = p.route[p.route.index(self.me) + 1]
        if next_hop == reverse:
            self.counters["rrep_invalid"] += 1
            return
        self._install(now, p.source_id, next_hop, reverse, p.route, p.rreq_id)
        self._send(p, reverse)
