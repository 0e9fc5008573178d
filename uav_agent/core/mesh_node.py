"""What every node of the mesh does, the BS and the UAVs alike.

A mesh node keeps its own repel-pheromone map (evaporating and diffusing every
``pheromone_period_s``), a neighbour table fed by the Hellos it hears, a routing scheme and a
radio layer, and sends a Hello every jittered Hello period (plus its whole map with the
whole-map merge option). Subclasses say what their Hello carries (``_make_hello``), which
cell they stand in (``_own_cell``) and what they know of themselves (``own_state``).

Layering: routing sits on the radio layer and never reaches past it. The radio layer holds
the MAC queue, the CBR sources and the packet ledger; the adapter (the in-process engine, or
a ``uav-agent`` process) is the channel: it grants slots (``data_serve``), carries bursts
to the next hop (``data_receive``) and tells the sender whether the next hop acknowledged
(``data_sent`` / ``data_link_failed``). Control packets travel as frames (``on_frame``).
"""

from __future__ import annotations

import math
from collections import Counter

import numpy as np

from uav_agent.core.frames import map_share, merge_heard, read_frame
from uav_agent.core.io import Frame, Record
from uav_agent.core.params import AgentParams
from uav_agent.mesh.hello import Hello
from uav_agent.mesh.neighbours import NeighbourParams, NeighbourTable, hello_interval
from uav_agent.mesh.pheromone_map import PheromoneMapShare, WidePheromoneMapShare
from uav_agent.mesh.planned_map import PlannedMap
from uav_agent.mesh.planned_points import PlannedPointsShare
from uav_agent.mobility.grid import Cell
from uav_agent.mobility.pheromone import PheromoneMap
from uav_agent.radio.burst import DataBurst
from uav_agent.radio.layer import RadioLayer, Transmission
from uav_agent.radio.ledger import LINK, PacketLedger
from uav_agent.routing.base import OwnState, RoutingScheme
from uav_agent.routing.registry import create_routing
from uav_agent.routing.relay import RelayRouting


def _triggered_at(pending: float, now: float, last_at: float, params: NeighbourParams) -> float:
    """When a message triggered at ``now`` goes out: a pending one stands; with triggering
    off (``triggered_gap_s`` 0) nothing is scheduled; else now, but no sooner than
    ``triggered_gap_s`` after the previous one (``last_at``)."""
    gap = params.triggered_gap_s
    if gap <= 0 or pending != math.inf:
        return pending
    return max(now, last_at + gap)


class MeshNode:
    """Pheromone map, neighbour table, routing, radio, Hello timer and frame queue."""

    def __init__(
        self,
        node_id: int,
        params: AgentParams,
        rng: np.random.Generator,
        *,
        is_bs: bool,
        who: str,
    ) -> None:
        self.node_id = node_id
        self.params = params
        self.rng = rng
        self._is_bs = is_bs
        self.pheromone = PheromoneMap(params.grid, params.evaporation, params.diffusion)
        self.neighbours = NeighbourTable(
            node_id,
            is_bs=is_bs,
            params=params.neighbours,
            plans_in_views=params.reads_planned_views,
        )
        # BS-CAP's gossip rule: what this node has heard of every UAV's next waypoint.
        self.planned_map: PlannedMap | None = (
            PlannedMap(node_id, params.planned_map_max_age_s) if params.gossips_plans else None
        )
        self.counters: Counter[str] = Counter()
        self._who = who
        start = params.start_time_s
        self._next_pheromone = start + params.pheromone_period_s
        # A random first Hello spreads the swarm's Hellos over the period.
        self._next_hello = start + float(rng.uniform(0.0, params.neighbours.hello_period_s))
        # A triggered Hello (between periodic ones) is due at this time; inf: none pending.
        self._triggered_hello = math.inf
        self._last_hello_at = -math.inf
        # A planned-points share passing news on between periodic ones (inf: none pending).
        self._triggered_share = math.inf
        self._last_share_at = -math.inf
        self._frames: list[Frame] = []
        self._records: list[Record] = []
        self._source = False
        self.radio = RadioLayer(node_id, params.radio, PacketLedger(params.metrics_window))
        # A generator of its own (spawned, so the node's own draws are unchanged by it).
        self.routing: RoutingScheme = create_routing(
            params.routing.scheme, self, params.routing, rng.spawn(1)[0]
        )
        if isinstance(self.routing, RelayRouting):
            # The scenario's relay parameters (the registry builds defaults); the BS checks
            # the links of the RREQs it answers with them too.
            self.routing.relay = params.relay

    # --- what routing may read of its node (routing.base.NodeView) --------------------------

    @property
    def is_bs(self) -> bool:
        return self._is_bs

    def own_state(self) -> OwnState | None:
        raise NotImplementedError

    def active_peers(self, now: float) -> frozenset[int]:
        return self.radio.active_peers(now)

    # --- control plane ----------------------------------------------------------------------

    def on_frame(self, now: float, data: bytes, sender: int | None = None) -> None:
        """A frame heard on the mesh (from ``sender`` when the channel knows it); malformed
        frames are counted and dropped."""
        packet = read_frame(data, self.counters, self._who)
        if packet is None:
            return
        if isinstance(packet, Hello):
            if packet.node_id == self.node_id:
                return
            self.counters["hellos_in"] += 1
            self.neighbours.on_hello(packet, now)
            merge_heard(self.pheromone, packet, self.params.whole_map_merge, self.counters)
            if self.planned_map is not None and self.planned_map.on_hello(now, packet):
                self._trigger_share(now)
        elif isinstance(packet, (PheromoneMapShare, WidePheromoneMapShare)):
            if packet.node_id != self.node_id:
                merge_heard(self.pheromone, packet, self.params.whole_map_merge, self.counters)
        elif isinstance(packet, PlannedPointsShare):
            if self.planned_map is None:
                self.counters["planned_shares_ignored"] += 1
            elif packet.node_id != self.node_id and self.planned_map.on_share(now, packet):
                self._trigger_share(now)
        else:
            self.counters["control_in"] += 1
            self.routing.on_packet(now, sender, packet)

    def on_unicast_failed(self, now: float, dest: int) -> None:
        """A unicast control frame to ``dest`` was not acknowledged: a link break."""
        self.counters["unicast_failed"] += 1
        self.routing.on_link_break(now, dest)

    # --- data plane (the channel drives these) ----------------------------------------------

    def has_data_work(self) -> bool:
        """Whether the radio has a source or a backlog (the channel may skip idle nodes)."""
        return self._source or self.radio.backlog() > 0

    def data_tick(self, now: float) -> None:
        """Generate due CBR packets and drop expired ones (start of a MAC frame)."""
        routing = self.routing
        self.radio.tick(now, lambda flow: routing.next_hop(now, flow) is not None)

    def data_serve(self, now: float, slots: float) -> list[Transmission]:
        """Use this frame's share of slots: the transmissions to attempt."""
        usable = self.radio.grant(slots)
        if usable <= 0:
            return []
        routing = self.routing
        return self.radio.serve(now, usable, lambda flow: routing.next_hop(now, flow))

    def data_next_hops(self, now: float) -> list[int]:
        """The next hops of the flows queued here, ascending: the nodes this frame's data
        is meant for, which the schedule must keep free of collisions."""
        routing = self.routing
        hops = {routing.next_hop(now, flow) for flow in self.radio.queue.flows()}
        return sorted(h for h in hops if h is not None)

    def data_receive(self, now: float, sender: int, burst: DataBurst) -> None:
        self.routing.on_data(now, burst.flow_id, sender)
        self.radio.receive(now, sender, burst, is_destination=self._is_bs)

    def data_sent(self, now: float, tx: Transmission) -> None:
        self.radio.sent(now, tx)

    def data_link_failed(self, now: float, tx: Transmission) -> None:
        self.radio.link_failed(now, tx)
        self.routing.on_link_break(now, tx.next_hop)

    def start_source(self, now: float) -> None:
        """This node streams data to the BS from now on: its flow (id = its node id)."""
        if self._source:
            return
        self._source = True
        self.radio.start_flow(now, self.node_id, self.params.radio.data_rate_mbps)
        self._record(now, "flow_started", flow=self.node_id)
        self.routing.start_flow(now, self.node_id)

    def radio_off(self, now: float) -> None:
        """The node has died: whatever its radio still held is lost (fate ``link``)."""
        for burst in self.radio.queue.drain():
            self.radio.ledger.settle(LINK, burst, now)
        self._source = False

    # --- timers -----------------------------------------------------------------------------

    def _mesh_deadline(self) -> float:
        # No wake-up for a neighbour's expiry: every query of the table is made at ``now``
        # and skips expired entries, so dropping them at the next wake-up (at most a
        # pheromone period later) changes nothing but saves a third of all wake-ups.
        return min(
            self._next_pheromone,
            self._next_hello,
            self._triggered_hello,
            self._triggered_share,
            self.routing.get_timer(),
        )

    def get_timer(self) -> float:
        return self._mesh_deadline()

    def _mesh_timers(self, now: float) -> None:
        """Pheromone steps, neighbour expiry, routing timers and the Hello, in that order."""
        p = self.params
        while now + 1e-9 >= self._next_pheromone:
            self.pheromone.evaporate_and_diffuse(self._own_cell())
            self._next_pheromone += p.pheromone_period_s
        self.neighbours.handle_timer(now)
        if now + 1e-9 >= self.routing.get_timer():
            self.routing.handle_timer(now)
        periodic = now + 1e-9 >= self._next_hello
        if periodic or now + 1e-9 >= self._triggered_hello:
            hello = self._make_hello(now)
            if hello is not None:
                self._frames.append(Frame(hello.encode()))
                self.counters["hellos_out"] += 1
                if not periodic:
                    self.counters["hellos_triggered"] += 1
                self._last_hello_at = now
                # The map share rides with the periodic Hello only: it is large, and the
                # triggered Hello is there for the plan, not the pheromone.
                if periodic and p.whole_map_merge:
                    self._frames.append(
                        Frame(map_share(self.node_id, now, self.pheromone, p.map_share_bits))
                    )
                # So does the planned-points share: a plan's change reaches the neighbours in
                # the triggered Hello itself, and the share relays it on at the next period.
                if periodic and self.planned_map is not None:
                    self._send_share(now)
            self._triggered_hello = math.inf
            if periodic:
                self._next_hello = now + hello_interval(self.rng, p.neighbours)
        if now + 1e-9 >= self._triggered_share:
            self._send_share(now)
            self.counters["planned_shares_triggered"] += 1

    def _send_share(self, now: float) -> None:
        """Send the planned-points share (it carries whatever news was pending)."""
        assert self.planned_map is not None
        self._frames.append(Frame(self.planned_map.share(now, self._planned_cell()).encode()))
        self.counters["planned_shares_out"] += 1
        self._last_share_at = now
        self._triggered_share = math.inf

    def _trigger_share(self, now: float) -> None:
        """Pass news of a plan on before the next periodic share (rate limited as the
        triggered Hello is)."""
        self._triggered_share = _triggered_at(
            self._triggered_share, now, self._last_share_at, self.params.neighbours
        )

    def _can_trigger_hello(self) -> bool:
        """Whether :meth:`_trigger_hello` would ask for a Hello now: triggered Hellos are on
        and none is pending. Lets a caller skip working out whether it should."""
        return self.params.neighbours.triggered_gap_s > 0 and self._triggered_hello == math.inf

    def _trigger_hello(self, now: float) -> None:
        """Ask for a Hello between periodic ones (rate limited: :func:`_triggered_at`)."""
        self._triggered_hello = _triggered_at(
            self._triggered_hello, now, self._last_hello_at, self.params.neighbours
        )

    def handle_timer(self, now: float) -> None:
        self._mesh_timers(now)

    def _own_cell(self) -> Cell | None:
        """The cell set back to 1.0 after each pheromone step (None: deposits nothing)."""
        return None

    def _make_hello(self, now: float) -> Hello | None:
        """This node's Hello now, or None when it has nothing to say yet."""
        raise NotImplementedError

    def _planned_cell(self) -> Cell | None:
        """The next-waypoint cell this node announces (None: the BS, or no plan yet)."""
        return None

    # --- outputs ----------------------------------------------------------------------------

    def frames_to_send(self) -> list[Frame]:
        out, self._frames = self._frames, []
        routed = self.routing.frames_to_send()
        if routed:
            out.extend(routed)
        return out

    def _record(self, now: float, kind: str, **details: object) -> None:
        self._records.append(Record(now, self.node_id, kind, dict(details)))

    def records(self) -> list[Record]:
        out, self._records = self._records, []
        routed = self.routing.records()
        if routed:
            out.extend(routed)
        return out
