"""What every routing scheme is: the interface between a node's routing and the rest of it.

A routing scheme is a sans-IO state machine per node (the BS included). The node feeds it
decoded control packets, link-break reports from the radio layer and timers; it answers
next-hop queries from the radio layer and hands back control frames to send and records
for the metrics. It reads its own node only through :class:`NodeView` (own telemetry, the
neighbour table built from Hellos, the radio layer's active links): what the node could
know in the air.

Record kinds the metrics rely on (``Record.details`` in brackets; ``flow`` is the flow id,
which is the source node's id):

* ``flow_started`` {flow}: a source starts its CBR flow (its target found).
* ``discovery`` {flow, rreq_id, attempt}: an RREQ sent by the source; ``attempt`` 0 starts a
  new discovery, 1.. are retries.
* ``rrep_choice`` {flow, chosen: [ids], cost, candidates: [{route, cost}]}: the source's pick.
* ``route_up`` {flow, route: [ids], hops, how}: the source has a valid route (``how`` is
  ``discovery`` or ``repair``).
* ``route_switch`` {flow, old: [ids], new: [ids], reason}: the source moved its flow to
  another route inside the pipe; the flow stays up (a switch is not a break).
* ``route_break`` {flow, route: [ids], reason}: the source lost its active route (``link``:
  a link break reported; ``rerr``: an RERR received; ``energy``; ``timeout``).
* ``discovery_failed`` {flow}: all RREQ retries went unanswered.
* ``rediscovery`` {flow, route: [ids], reason}: Pipe: the active route fails eq. 2
  (``lifetime``) or 3 (``energy``) and the pipe holds no alternative: a new discovery
  starts while the route keeps carrying the flow (make before break; not a break).
* ``mask_on`` / ``mask_off`` {flow, cell: [ix, iy], orientation}: TC-Pipe mask announced
  by a route node / retracted.
* ``pipe`` {flow, pipe: [ids]}: Pipe schemes: the source's pipe (its route and the nodes
  the last Notify_Source lists, ascending) whenever a Notify_Source changes that set, and
  ``[]`` when a new route drops it until its first Notify_Source. For displays (the SITL
  live map); no metric reads it.
* ``relay_on`` / ``relay_off`` {flow, point: [e, n]}: Relay: a node became a relay / stopped.

Values the schemes use beyond those (see each scheme's module): ``route_switch`` reasons
``lifetime``, ``energy``, ``shorter`` and ``rediscovery`` (the pick of a make-before-break
discovery replaces the old route); ``rrep_choice``
costs are None for candidates outside eq. 4's set (and for the chosen route when no
candidate was admissible); ``mask_*`` orientation is ``east_west`` or ``north_south``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Protocol

import numpy as np

from uav_agent.core.io import Frame, Record
from uav_agent.mesh.hello import MaskAnnouncement, NeighbourEntry
from uav_agent.mesh.neighbours import NeighbourTable
from uav_agent.mobility.grid import Grid, Vec2
from uav_agent.routing.metrics import PipeCostParams
from uav_agent.values import fast_frozen_init


@dataclass(frozen=True, slots=True)
class RoutingParams:
    """Every routing scheme's parameters (scenario sections ``routing`` and ``radio``)."""

    scheme: str = "tc-pipe"
    cost: PipeCostParams = field(default_factory=PipeCostParams)
    """Eqs. 2-4: w1, w2, alpha, hc_slack, TTL, En_th, delta_e."""
    grid: Grid = field(default_factory=Grid)
    radio_range_m: float = 1000.0
    llt_cap_s: float = 300.0
    bs_id: int = 0
    pipe_hops: int = 2
    notify_period_s: float = 2.0
    rrep_window_s: float = 0.5
    bs_answer_window_s: float = 0.1
    node_traversal_time_s: float = 0.04
    """RFC 3561 NODE_TRAVERSAL_TIME: one hop's traversal, queueing included (40 ms)."""
    net_diameter_hops: int = 15
    """RFC 3561 NET_DIAMETER: the most hops a route may have (RFC: 35; here the Hello's
    hop-count limit)."""
    rreq_retries: int = 2
    """RFC 3561 RREQ_RETRIES: retries of a discovery before it is given up."""
    discovery_holdoff_s: float = 0.0
    """After a discovery is given up, the source waits this long before a new one. RFC 3561
    has none: a source with data to send starts again (a continuous flow always has)."""
    rreq_distance_slack_m: float = 250.0
    """Pipe: a UAV forwards an RREQ copy only if it is less than this much farther from the
    BS than the node it heard the copy from (0: strictly closer)."""
    rreq_cache_s: float = 6.0
    tc_threshold: int = 2
    mask_range_factor: float = 1.0
    route_timeout_s: float = 10.0
    """An intermediate node's entry for a flow lapses after this long without data or
    control traffic of that flow (AODV's ACTIVE_ROUTE_TIMEOUT is 3 s; routes here carry
    CBR data, so any quiet means the flow moved elsewhere)."""
    active_link_window_s: float = 2.0
    """A link is active if it carried data within this long (the Hello period; for IL)."""
    max_pipe_routes: int = 64
    """A pipe search weighs at most this many routes, fewest hops first."""
    bs_position: Vec2 = (3000.0, 200.0)
    """Where the BS is (known to every node: Pipe sends RREQs only toward it)."""
    rreq_copies: int = 3
    """Pipe: distinct copies of one RREQ (origin, rreq id) a node forwards at most, so that
    several routes reach the BS without a broadcast storm."""

    @property
    def net_traversal_time_s(self) -> float:
        """RFC 3561 NET_TRAVERSAL_TIME = 2 x NODE_TRAVERSAL_TIME x NET_DIAMETER: the wait
        for an RREP to the first RREQ of a discovery (1.2 s with the defaults)."""
        return 2.0 * self.node_traversal_time_s * self.net_diameter_hops

    def rrep_wait_s(self, attempt: int) -> float:
        """The wait for an RREP after the RREQ of ``attempt`` (0 = the first): RFC 3561's
        binary exponential backoff, ``NET_TRAVERSAL_TIME x 2^attempt``."""
        return self.net_traversal_time_s * 2.0**attempt


@fast_frozen_init
@dataclass(frozen=True, slots=True)
class OwnState:
    """The node's own state: its autopilot's telemetry (the BS: fixed position, full energy),
    and the loiter circle it was commanded to fly, if any (``loiter_centre`` None and
    ``loiter_radius_m`` 0 when it is not loitering): link lifetimes to a loitering node are
    predicted along its circle."""

    position: Vec2
    velocity: Vec2
    energy_pct: float
    loiter_centre: Vec2 | None = None
    loiter_radius_m: float = 0.0


class NodeView(Protocol):
    """What a routing scheme may read of its own node."""

    @property
    def node_id(self) -> int: ...

    @property
    def is_bs(self) -> bool: ...

    @property
    def neighbours(self) -> NeighbourTable:
        """Live 1-hop neighbours from their Hellos (position, velocity, En, IL, hop count,
        mask, per-neighbour lists)."""
        ...

    def own_state(self) -> OwnState | None:
        """Own position, velocity and energy; None before the first telemetry."""
        ...

    def active_peers(self, now: float) -> frozenset[int]:
        """Neighbours this node exchanged data with in the last active-link window."""
        ...


class FlowState(StrEnum):
    """A source's route state for its flow (an explicit state table per flow)."""

    IDLE = "idle"
    """No flow yet, or waiting (backoff) after a failed discovery."""
    DISCOVERING = "discovering"
    """RREQ sent, waiting for a first RREP (retried with doubling timeouts)."""
    COLLECTING = "collecting"
    """First RREP in; collecting more for ``rrep_window_s`` (Pipe)."""
    ACTIVE = "active"
    """A valid route carries the flow."""
    REDISCOVERING = "rediscovering"
    """Pipe: a route carries the flow while a new discovery runs (make before break): its
    predicted lifetime or energy fails and the pipe holds no alternative."""
    RECOLLECTING = "recollecting"
    """Pipe: as REDISCOVERING, with the new discovery's first RREP in: collecting more."""


ROUTED_STATES = frozenset({FlowState.ACTIVE, FlowState.REDISCOVERING, FlowState.RECOLLECTING})
"""The states in which the source has a route that carries its flow."""


class RoutingScheme(ABC):
    """One node's routing. Subclasses: AODV, Pipe, TC-Pipe, Relay (ConCov-Pipe is Pipe)."""

    def __init__(self, node: NodeView, params: RoutingParams, rng: np.random.Generator) -> None:
        self.node = node
        self.params = params
        self.rng = rng
        self.counters: Counter[str] = Counter()
        """Dropped, stale and otherwise unremarkable inputs, by kind (summed over the nodes
        into a run's ``extra.routing_counters``: docs/results.md)."""

    # --- inputs -----------------------------------------------------------------------------

    @abstractmethod
    def start_flow(self, now: float, flow_id: int) -> None:
        """This node is a source from now on (its target found): discover a route."""

    @abstractmethod
    def on_packet(self, now: float, sender: int | None, packet: object) -> None:
        """A decoded control packet (Rreq, Rrep, Rerr, NotifySource, RouteSetup) heard from
        ``sender`` (the previous hop, when the radio layer knows it)."""

    @abstractmethod
    def on_link_break(self, now: float, neighbour: int) -> None:
        """The radio layer's report: a unicast to ``neighbour`` went unacknowledged."""

    def on_data(self, now: float, flow_id: int, sender: int) -> None:  # noqa: B027
        """Data of ``flow_id`` arrived from ``sender`` (keeps route entries alive)."""

    @abstractmethod
    def handle_timer(self, now: float) -> None: ...

    @abstractmethod
    def get_timer(self) -> float:
        """Next deadline (``math.inf`` for none)."""

    # --- queries ----------------------------------------------------------------------------

    @abstractmethod
    def next_hop(self, now: float, flow_id: int) -> int | None:
        """Where data of ``flow_id`` goes from this node, or None (no route here)."""

    @abstractmethod
    def flow_state(self, flow_id: int) -> FlowState:
        """The source's state for its flow (IDLE on nodes that are not its source)."""

    @abstractmethod
    def active_route(self, flow_id: int) -> tuple[int, ...] | None:
        """The source's active route (source first, BS last), or None."""

    def on_route(self, now: float) -> bool:
        """Whether this node currently carries some flow (source, relay hop or BS)."""
        return False

    def mask(self, now: float) -> MaskAnnouncement | None:
        """TC-Pipe: the mask this node announces in its Hello now, or None."""
        return None

    def pipe_nodes(self, flow_id: int) -> tuple[int, ...]:
        """Pipe schemes: the pipe of the source's flow as last reported (empty otherwise)."""
        return ()

    def relay_point(self, now: float) -> Vec2 | None:
        """Relay: the point this node must loiter at as a relay, or None (keep covering)."""
        return None

    def neighbour_list(self, now: float) -> Sequence[NeighbourEntry]:
        """The per-neighbour list this node's Hello carries now (empty unless on or next
        to an active route)."""
        return ()

    def interfering_links(self, now: float) -> int:
        """This node's IL: active links with an endpoint within R of it (0..255)."""
        return 0

    # --- outputs ----------------------------------------------------------------------------

    @abstractmethod
    def frames_to_send(self) -> list[Frame]: ...

    @abstractmethod
    def records(self) -> list[Record]: ...
