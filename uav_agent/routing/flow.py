"""A source's route state for its flow: events, actions and the explicit transition tables.

Everything that changes a source's :class:`~uav_agent.routing.base.FlowState` is a
:class:`FlowEvent` looked up in a table ``(state, event) -> (action, next state)``
(h2-style). The coordinator sets the next state, then runs the action; an action may fire a
follow-up event (e.g. "no route left") from the new state. A pair missing from the table is
ignored and counted (:attr:`SourceFlow.ignored`): e.g. a late RREP while ACTIVE, or a link
break while DISCOVERING.

Each state has at most one deadline (:attr:`SourceFlow.deadline_s`); when it passes, the
state's timer event fires (:data:`TIMER_EVENT`).

AODV (and Relay)::

    state        event        action               next
    IDLE         START        start_discovery      DISCOVERING
    IDLE         BACKOFF_END  start_discovery      DISCOVERING
    DISCOVERING  RREP         accept_route         ACTIVE
    DISCOVERING  TIMEOUT      retry_discovery      DISCOVERING   (fires GIVE_UP when out)
    DISCOVERING  GIVE_UP      fail_discovery       IDLE          (BACKOFF_END at once, or
                                                                  after discovery_holdoff_s)
    ACTIVE       LINK_BREAK   break_and_discover   DISCOVERING
    ACTIVE       RERR         break_and_discover   DISCOVERING

Pipe (and TC-Pipe, ConCov-Pipe)::

    state        event           action               next
    IDLE         START           start_discovery      DISCOVERING
    IDLE         BACKOFF_END     start_discovery      DISCOVERING
    DISCOVERING  RREP            collect_first        COLLECTING    (window deadline)
    DISCOVERING  TIMEOUT         retry_discovery      DISCOVERING   (fires GIVE_UP when out)
    DISCOVERING  GIVE_UP         fail_discovery       IDLE
    COLLECTING   RREP            collect_rrep         COLLECTING
    COLLECTING   WINDOW_END      choose_route         ACTIVE
    ACTIVE       NOTIFY          recheck_route        ACTIVE        (fires NO_ROUTE if none)
    ACTIVE       LINK_BREAK      break_and_repair     ACTIVE        (fires NO_ROUTE if none)
    ACTIVE       RERR            break_and_repair     ACTIVE        (fires NO_ROUTE if none)
    ACTIVE       NOTIFY_TIMEOUT  break_and_discover   DISCOVERING
    ACTIVE       NO_ROUTE        start_discovery      DISCOVERING
    ACTIVE       REDISCOVER      start_rediscovery    REDISCOVERING (route kept)
    REDISCOVERING  RREP          collect_first        RECOLLECTING  (window deadline)
    REDISCOVERING  TIMEOUT       retry_discovery      REDISCOVERING (fires GIVE_UP when out)
    REDISCOVERING  GIVE_UP       fail_rediscovery     ACTIVE        (route kept)
    REDISCOVERING  NOTIFY        keep_notify          REDISCOVERING
    REDISCOVERING  LINK_BREAK    drop_route           DISCOVERING   (discovery runs on)
    REDISCOVERING  RERR          drop_route           DISCOVERING
    RECOLLECTING   RREP          collect_rrep         RECOLLECTING
    RECOLLECTING   WINDOW_END    choose_route         ACTIVE        (a switch, not a break)
    RECOLLECTING   NOTIFY        keep_notify          RECOLLECTING
    RECOLLECTING   LINK_BREAK    drop_route           COLLECTING    (collection runs on)
    RECOLLECTING   RERR          drop_route           COLLECTING

Make before break (``algorithms.md``, "Route maintenance"): a route that fails the
lifetime or energy condition with no alternative in the pipe keeps carrying the flow while
a new discovery runs (REDISCOVERING, RECOLLECTING); only a failed unicast on it (a link
break or a RERR) drops it, and the discovery then runs on without it.

Retry timing (RFC 3561 6.3, every scheme): the wait for an RREP after attempt ``k`` is
``NET_TRAVERSAL_TIME x 2^k`` (:meth:`~uav_agent.routing.base.RoutingParams.rrep_wait_s`);
after ``rreq_retries`` retries the discovery is given up (``discovery_failed``) and, with
``discovery_holdoff_s`` 0 (the default: a continuous flow always has data to send), a new
one starts at once. A rediscovery given up leaves the flow on its route; the next
Notify_Source re-check starts another if the route still fails.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import StrEnum

from uav_agent.mesh.routing_packets import NotifySource
from uav_agent.routing.base import FlowState
from uav_agent.routing.metrics import CandidateRoute
from uav_agent.routing.pipe_graph import LinkKey


class FlowEvent(StrEnum):
    """What can happen to a source's flow."""

    START = "start"
    """start_flow: the target was found."""
    RREP = "rrep"
    """An RREP answering the current discovery."""
    TIMEOUT = "timeout"
    """The discovery timer ran out without an RREP."""
    GIVE_UP = "give_up"
    """All retries were used (follow-up of TIMEOUT)."""
    WINDOW_END = "window_end"
    """The RREP collection window closed."""
    BACKOFF_END = "backoff_end"
    """The wait after a failed discovery is over."""
    LINK_BREAK = "link_break"
    """The radio layer reports the unicast to the route's next hop unacknowledged."""
    RERR = "rerr"
    """A RERR for the active route came back from the next hop."""
    NOTIFY = "notify"
    """A Notify_Source for the active route."""
    NOTIFY_TIMEOUT = "notify_timeout"
    """No Notify_Source for ``route_timeout_s``: the BS no longer hears the flow."""
    NO_ROUTE = "no_route"
    """The pipe holds no usable route (follow-up of NOTIFY, LINK_BREAK, RERR)."""
    REDISCOVER = "rediscover"
    """The active route fails eq. 2 or 3 and the pipe holds no alternative (follow-up of
    NOTIFY): discover anew while the route still carries the flow."""


class Action(StrEnum):
    """What a transition does (implemented by the coordinator)."""

    START_DISCOVERY = "start_discovery"
    RETRY_DISCOVERY = "retry_discovery"
    FAIL_DISCOVERY = "fail_discovery"
    ACCEPT_ROUTE = "accept_route"
    COLLECT_FIRST = "collect_first"
    COLLECT_RREP = "collect_rrep"
    CHOOSE_ROUTE = "choose_route"
    RECHECK_ROUTE = "recheck_route"
    BREAK_AND_DISCOVER = "break_and_discover"
    BREAK_AND_REPAIR = "break_and_repair"
    START_REDISCOVERY = "start_rediscovery"
    FAIL_REDISCOVERY = "fail_rediscovery"
    KEEP_NOTIFY = "keep_notify"
    DROP_ROUTE = "drop_route"


S = FlowState
E = FlowEvent
A = Action

Transitions = Mapping[tuple[FlowState, FlowEvent], tuple[Action, FlowState]]

AODV_TRANSITIONS: Transitions = {
    (S.IDLE, E.START): (A.START_DISCOVERY, S.DISCOVERING),
    (S.IDLE, E.BACKOFF_END): (A.START_DISCOVERY, S.DISCOVERING),
    (S.DISCOVERING, E.RREP): (A.ACCEPT_ROUTE, S.ACTIVE),
    (S.DISCOVERING, E.TIMEOUT): (A.RETRY_DISCOVERY, S.DISCOVERING),
    (S.DISCOVERING, E.GIVE_UP): (A.FAIL_DISCOVERY, S.IDLE),
    (S.ACTIVE, E.LINK_BREAK): (A.BREAK_AND_DISCOVER, S.DISCOVERING),
    (S.ACTIVE, E.RERR): (A.BREAK_AND_DISCOVER, S.DISCOVERING),
}
"""AODV's and Relay's source (see the module docstring)."""

PIPE_TRANSITIONS: Transitions = {
    (S.IDLE, E.START): (A.START_DISCOVERY, S.DISCOVERING),
    (S.IDLE, E.BACKOFF_END): (A.START_DISCOVERY, S.DISCOVERING),
    (S.DISCOVERING, E.RREP): (A.COLLECT_FIRST, S.COLLECTING),
    (S.DISCOVERING, E.TIMEOUT): (A.RETRY_DISCOVERY, S.DISCOVERING),
    (S.DISCOVERING, E.GIVE_UP): (A.FAIL_DISCOVERY, S.IDLE),
    (S.COLLECTING, E.RREP): (A.COLLECT_RREP, S.COLLECTING),
    (S.COLLECTING, E.WINDOW_END): (A.CHOOSE_ROUTE, S.ACTIVE),
    (S.ACTIVE, E.NOTIFY): (A.RECHECK_ROUTE, S.ACTIVE),
    (S.ACTIVE, E.LINK_BREAK): (A.BREAK_AND_REPAIR, S.ACTIVE),
    (S.ACTIVE, E.RERR): (A.BREAK_AND_REPAIR, S.ACTIVE),
    (S.ACTIVE, E.NOTIFY_TIMEOUT): (A.BREAK_AND_DISCOVER, S.DISCOVERING),
    (S.ACTIVE, E.NO_ROUTE): (A.START_DISCOVERY, S.DISCOVERING),
    (S.ACTIVE, E.REDISCOVER): (A.START_REDISCOVERY, S.REDISCOVERING),
    (S.REDISCOVERING, E.RREP): (A.COLLECT_FIRST, S.RECOLLECTING),
    (S.REDISCOVERING, E.TIMEOUT): (A.RETRY_DISCOVERY, S.REDISCOVERING),
    (S.REDISCOVERING, E.GIVE_UP): (A.FAIL_REDISCOVERY, S.ACTIVE),
    (S.REDISCOVERING, E.NOTIFY): (A.KEEP_NOTIFY, S.REDISCOVERING),
    (S.REDISCOVERING, E.LINK_BREAK): (A.DROP_ROUTE, S.DISCOVERING),
    (S.REDISCOVERING, E.RERR): (A.DROP_ROUTE, S.DISCOVERING),
    (S.RECOLLECTING, E.RREP): (A.COLLECT_RREP, S.RECOLLECTING),
    (S.RECOLLECTING, E.WINDOW_END): (A.CHOOSE_ROUTE, S.ACTIVE),
    (S.RECOLLECTING, E.NOTIFY): (A.KEEP_NOTIFY, S.RECOLLECTING),
    (S.RECOLLECTING, E.LINK_BREAK): (A.DROP_ROUTE, S.COLLECTING),
    (S.RECOLLECTING, E.RERR): (A.DROP_ROUTE, S.COLLECTING),
}
"""Pipe's, TC-Pipe's and ConCov-Pipe's source (see the module docstring)."""

TIMER_EVENT: Mapping[FlowState, FlowEvent] = {
    S.IDLE: E.BACKOFF_END,
    S.DISCOVERING: E.TIMEOUT,
    S.COLLECTING: E.WINDOW_END,
    S.ACTIVE: E.NOTIFY_TIMEOUT,
    S.REDISCOVERING: E.TIMEOUT,
    S.RECOLLECTING: E.WINDOW_END,
}
"""The event a state's deadline fires."""


@dataclass(frozen=True, slots=True)
class Trigger:
    """What came with an event: the reason, and what broke (for a repair in the pipe)."""

    reason: str = ""
    candidate: CandidateRoute | None = None
    route_id: int = 0
    cut_links: frozenset[LinkKey] = frozenset()
    cut_nodes: frozenset[int] = frozenset()
    notify: NotifySource | None = None


REPAIR_CUT_HOLD_S = 2.0
"""How long a failed hop stays out of the source's repairs: a Hello period (2 s), after
which a neighbour that is still there has been heard again."""


@dataclass(slots=True)
class SourceFlow:
    """A source's flow: its state, deadline and what the current state needs."""

    flow_id: int
    state: FlowState = FlowState.IDLE
    deadline_s: float = math.inf
    next_rreq_id: int = 1
    attempt: int = 0
    """Retries of the current discovery so far (0 = the first RREQ)."""
    rreq_ids: set[int] = field(default_factory=set)
    """The RREQ ids of the current discovery: an RREP to any of them answers it."""
    route: tuple[int, ...] | None = None
    route_id: int = 0
    admissible: bool = True
    """Whether the active route met eqs. 2 and 3 when last checked (a fallback route that
    did not is kept until it breaks, so that it is not rediscovered every notify period)."""
    next_setup_id: int = 1
    candidates: dict[tuple[int, ...], CandidateRoute] = field(default_factory=dict)
    notify: NotifySource | None = None
    """The last Notify_Source for the active route: the pipe a repair searches."""
    pipe_recorded: tuple[int, ...] = ()
    """The pipe the last ``pipe`` record gave (empty since the route last changed)."""
    ignored: Counter[tuple[FlowState, FlowEvent]] = field(default_factory=Counter)
    repair_cut_s: float = -math.inf
    """When the last of the cuts below was made. A repair excludes every link and node that
    failed within ``REPAIR_CUT_HOLD_S`` of the one before, not only the last: two routes
    whose first hops both failed would otherwise replace each other at every unacknowledged
    frame (5,000 times within one instant of a run)."""
    repair_cut_links: frozenset[LinkKey] = frozenset()
    repair_cut_nodes: frozenset[int] = frozenset()
