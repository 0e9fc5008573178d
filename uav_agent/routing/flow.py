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
    DISCOVERING  GIVE_UP      fail_discovery       IDLE          (backoff deadline)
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
}
"""Pipe's, TC-Pipe's and ConCov-Pipe's source (see the module docstring)."""

TIMER_EVENT: Mapping[FlowState, FlowEvent] = {
    S.IDLE: E.BACKOFF_END,
    S.DISCOVERING: E.TIMEOUT,
    S.COLLECTING: E.WINDOW_END,
    S.ACTIVE: E.NOTIFY_TIMEOUT,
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
    ignored: Counter[tuple[FlowState, FlowEvent]] = field(default_factory=Counter)
