"""One node's radio: CBR sources, the EDF MAC queue, TDMA slot credit, and packet fates.

Sans-IO: the engine (or a SITL adapter) calls, once per MAC frame, :meth:`RadioLayer.tick`
(generate, expire), computes every node's share with :mod:`uav_agent.radio.tdma`, then
:meth:`RadioLayer.grant` and :meth:`RadioLayer.serve`; it delivers each
:class:`Transmission` and reports back with :meth:`RadioLayer.sent` (acknowledged) or
:meth:`RadioLayer.link_failed` (no acknowledgement after ``mac_retry_limit`` retries), and
hands arriving bursts to the receiver's :meth:`RadioLayer.receive`. Routing is consulted
only through the ``has_route`` / ``next_hop`` callables.

Conservation: every packet a source generates is passed to ``ledger.generated`` once, and
leaves the node in exactly one of three ways: settled in the ledger, handed out in a
:class:`Transmission` (which the engine must answer with ``sent`` + the next hop's
``receive``, or with ``link_failed``), or still queued (settled by :meth:`flush`).
"""

from __future__ import annotations

import collections
import logging
import math
from collections.abc import Callable
from dataclasses import dataclass

from uav_agent.radio.burst import DataBurst
from uav_agent.radio.ledger import DELIVERED, IN_FLIGHT, LINK, NO_ROUTE, QUEUE, TTL, PacketLedger
from uav_agent.radio.queue import TxQueue
from uav_agent.radio.tdma import slots_per_frame
from uav_agent.radio.traffic import CbrSource
from uav_agent.values import fast_frozen_init

logger = logging.getLogger(__name__)

#: Credit within this much of a whole slot counts as the slot: sums of fractional shares
#: (0.4 + 0.4 + ...) land an ulp below the integer they mean.
CREDIT_EPS = 1e-9

#: Slot credit is capped at this many frames' worth of slots, so a node cannot hoard.
CREDIT_CAP_FRAMES = 2.0


@dataclass(frozen=True, slots=True)
class RadioParams:
    """Channel, traffic and MAC constants of a node's radio (``docs/radio.md``)."""

    channel_rate_mbps: float = 11.0
    packet_bytes: int = 1500
    ttl_s: float = 3.0
    data_rate_mbps: float = 2.0
    queue_limit_packets: int = 10000
    interference_hops: int = 2
    min_control_slots: int = 1
    mac_retry_limit: int = 3
    mac_frame_s: float = 0.1
    active_link_window_s: float = 2.0
    max_hold_s: float = 0.5

    def __post_init__(self) -> None:
        if not (
            self.channel_rate_mbps > 0
            and self.packet_bytes >= 1
            and self.ttl_s > 0
            and self.data_rate_mbps > 0
            and self.queue_limit_packets >= 0
            and self.interference_hops >= 1
            and self.min_control_slots >= 0
            and self.mac_retry_limit >= 0
            and self.mac_frame_s > 0
            and self.active_link_window_s >= 0
            and self.max_hold_s > 0
        ):
            raise ValueError(f"RadioParams: a value is out of range: {self}")

    @property
    def packet_bits(self) -> int:
        return self.packet_bytes * 8

    @property
    def slot_s(self) -> float:
        """One data packet at the channel rate (1.09 ms at 1500 B, 11 Mbit/s)."""
        return self.packet_bits / (self.channel_rate_mbps * 1e6)

    @property
    def slots_per_frame(self) -> float:
        """Data slots in a MAC frame (91.67 at 0.1 s, 11 Mbit/s, 1500 B)."""
        return slots_per_frame(self.mac_frame_s, self.channel_rate_mbps * 1e6, self.packet_bytes)


@fast_frozen_init
@dataclass(frozen=True, slots=True)
class Transmission:
    """A unicast of ``burst`` from ``sender`` to ``next_hop`` (hops not yet incremented:
    the receiver does that)."""

    sender: int
    next_hop: int
    burst: DataBurst


class RadioLayer:
    """The data radio of node ``node_id``; fates go to ``ledger`` (shared or per node)."""

    def __init__(self, node_id: int, params: RadioParams, ledger: PacketLedger) -> None:
        self.node_id = node_id
        self.params = params
        self.ledger = ledger
        self.queue = TxQueue(params.queue_limit_packets)
        self.counters: collections.Counter[str] = collections.Counter()
        self._sources: dict[int, CbrSource] = {}
        self._credit = 0.0
        self._peers: dict[int, float] = {}  # peer -> last data exchange (sent acked / received)

    # --- traffic ----------------------------------------------------------------------

    def start_flow(self, now: float, flow_id: int, rate_mbps: float | None = None) -> None:
        """Be the CBR source of ``flow_id`` from ``now`` on. Starting a running flow again
        with the same rate does nothing; with another rate, the packets due so far are
        generated and the flow continues at the new rate, its numbering unbroken."""
        rate_bps = (self.params.data_rate_mbps if rate_mbps is None else rate_mbps) * 1e6
        first_seq = 0
        old = self._sources.get(flow_id)
        if old is not None:
            if old.rate_bps == rate_bps:
                return
            self._generate(old, now)
            first_seq = old.next_seq
        self._sources[flow_id] = CbrSource(
            flow_id, rate_bps, self.params.packet_bytes, self.params.ttl_s, now, first_seq=first_seq
        )

    def stop_flow(self, now: float, flow_id: int) -> None:
        """Stop being the source of ``flow_id`` (its packets due before ``now`` are still
        generated); queued packets stay queued."""
        source = self._sources.pop(flow_id, None)
        if source is not None:
            self._generate(source, now)

    def flows(self) -> list[int]:
        """Flows this node is the source of, sorted."""
        return sorted(self._sources)

    def tick(self, now: float, has_route: Callable[[int], bool]) -> None:
        """Generate the packets due before ``now``, then drop those past their deadline:
        ``ttl`` if ``has_route(flow_id)`` now, ``no_route`` otherwise."""
        for flow_id in sorted(self._sources):
            self._generate(self._sources[flow_id], now)
        self._expire(now, has_route)

    def backlog(self) -> int:
        """Packets queued."""
        return len(self.queue)

    def due_split(self) -> list[tuple[int, int]]:
        """The backlog by deadline class (one MAC frame each): ``(class, packets)`` pairs,
        ascending. A node announces it with its demand, and the frame's shares go earliest
        deadline first across nodes too (:func:`uav_agent.radio.schedule.frame_schedule`)."""
        return self.queue.due_split(self.params.mac_frame_s)

    # --- MAC --------------------------------------------------------------------------

    def grant(self, slots: float) -> int:
        """Add this frame's share ``slots`` to the credit; return the whole slots usable
        now. The fraction carries over (0.4 a frame gives 2 slots in 5 frames); slots
        returned but not used are gone; credit is capped at
        :data:`CREDIT_CAP_FRAMES` frames of slots."""
        cap = CREDIT_CAP_FRAMES * self.params.slots_per_frame
        self._credit = min(self._credit + max(0.0, slots), cap)
        whole = math.floor(self._credit + CREDIT_EPS)
        self._credit = max(0.0, self._credit - whole)
        return whole

    def serve(
        self, now: float, slots: int, next_hop: Callable[[int], int | None]
    ) -> list[Transmission]:
        """Up to ``slots`` packets, EDF among the flows with a next hop, as transmissions.

        Packets past their deadline at ``now`` are dropped first (as in :meth:`tick`, with
        "has a next hop" for "has a route"), so nothing stale is ever sent. Consecutive
        popped bursts to the same next hop that continue each other are joined into one.
        """
        hops: dict[int, int | None] = {}

        def hop(flow_id: int) -> int | None:
            if flow_id not in hops:  # one routing lookup per flow and frame
                hops[flow_id] = next_hop(flow_id)
            return hops[flow_id]

        self._expire(now, lambda f: hop(f) is not None)
        out: list[Transmission] = []
        for burst in self.queue.pop(slots, lambda f: hop(f) is not None):
            nh = hops[burst.flow_id]
            assert nh is not None  # pop only serves eligible flows
            if out and out[-1].next_hop == nh:
                joined = out[-1].burst.join(burst)
                if joined is not None:
                    out[-1] = Transmission(self.node_id, nh, joined)
                    continue
            out.append(Transmission(self.node_id, nh, burst))
        self.counters["data_slots_used"] += sum(tx.burst.count for tx in out)
        return out

    def receive(self, now: float, sender: int, burst: DataBurst, is_destination: bool) -> None:
        """Data from ``sender`` arrived: deliver it here or queue it one hop further."""
        self._peers[sender] = now
        arrived = burst.hopped()
        self.counters["data_packets_received"] += burst.count
        if is_destination:
            self.ledger.settle(DELIVERED, arrived, now)
            self.counters["data_packets_delivered"] += burst.count
            return
        refused = self.queue.push(arrived, now)
        if refused is not None:
            self._drop(QUEUE, refused, now)

    def sent(self, now: float, tx: Transmission) -> None:
        """``tx`` was acknowledged by its next hop."""
        self._peers[tx.next_hop] = now
        self.counters["data_packets_sent"] += tx.burst.count
        self.counters["data_bytes_sent"] += tx.burst.count * self.params.packet_bytes

    def link_failed(self, now: float, tx: Transmission) -> None:
        """``tx`` went unacknowledged after ``mac_retry_limit`` retries: its packets are
        lost (routing hears of the break from the caller)."""
        logger.debug(
            "node %d: link to %d failed, %d packets of flow %d lost",
            self.node_id,
            tx.next_hop,
            tx.burst.count,
            tx.burst.flow_id,
        )
        self.counters["link_failures"] += 1
        self._drop(LINK, tx.burst, now)

    def active_peers(self, now: float) -> frozenset[int]:
        """Peers data was exchanged with (acknowledged or received) within
        ``active_link_window_s`` of ``now``."""
        horizon = now - self.params.active_link_window_s
        stale = [p for p, t in self._peers.items() if t < horizon]
        for p in stale:
            del self._peers[p]
        return frozenset(self._peers)

    def flush(self, now: float) -> None:
        """End of run: settle everything still queued as in flight."""
        for burst in self.queue.drain():
            self.ledger.settle(IN_FLIGHT, burst, now)
            self.counters["data_packets_in_flight"] += burst.count

    # --- internals --------------------------------------------------------------------

    def _generate(self, source: CbrSource, now: float) -> None:
        burst = source.generate(now)
        if burst is None:
            return
        self.ledger.generated(burst)
        self.counters["data_packets_generated"] += burst.count
        refused = self.queue.push(burst, now)
        if refused is not None:
            self._drop(QUEUE, refused, now)

    def _expire(self, now: float, has_route: Callable[[int], bool]) -> None:
        routed: dict[int, bool] = {}
        for burst in self.queue.expire(now):
            if burst.flow_id not in routed:
                routed[burst.flow_id] = has_route(burst.flow_id)
            self._drop(TTL if routed[burst.flow_id] else NO_ROUTE, burst, now)
        for burst in self.queue.drop_held(now, self.params.max_hold_s):
            self._drop(QUEUE, burst, now)

    def _drop(self, fate: str, burst: DataBurst, now: float) -> None:
        self.ledger.settle(fate, burst, now)
        self.counters[f"data_packets_{fate}"] += burst.count
