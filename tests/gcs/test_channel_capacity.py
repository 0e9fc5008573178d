"""The engine's data channel on static chains: capacity, overload, sharing, interference hops.

No mobility and no routing protocol: each node of a chain forwards to a fixed next hop, and
:class:`gcs.engine.channel.DataChannel` runs the MAC frames over the nodes' real radio
layers, exactly as the engine does. A chain of ``hops`` links has the BS (node 0) at x = 0
and node ``k`` at ``k * SPACING_M``; the source is the last node. At 600 m spacing a node
hears only its chain neighbours, yet a bystander can be a common neighbour of nodes three
hops apart (1800 m), which a rule that counted silent nodes would turn into conflicts.

The capacity arithmetic (``docs/radio.md``): a frame of 0.1 s holds 91 whole slots; along
a chain three consecutive transmitters conflict pairwise (2 hops), so three colours share
the 91 slots less a control slot each: 88 / 3 = 29.3 slots a frame, 3.5 Mbit/s at 1500 B.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import cast

import numpy as np
import pytest

from gcs.engine.channel import DataChannel, shares_by_node
from uav_agent.core.mesh_node import MeshNode
from uav_agent.radio.burst import DataBurst
from uav_agent.radio.layer import RadioLayer, RadioParams, Transmission
from uav_agent.radio.ledger import DELIVERED, GENERATED, PacketLedger

R_M = 1000.0
SPACING_M = 600.0
FRAME_S = 0.1
WARMUP_S = 10.0


@dataclass
class ChainNode:
    """What :class:`DataChannel` needs of a node: a radio layer and a fixed next hop for
    every flow (None: the destination)."""

    node_id: int
    radio: RadioLayer
    next_hop: int | None
    source: bool = False
    received_from: list[int] = field(default_factory=list)

    def has_data_work(self) -> bool:
        return self.source or self.radio.backlog() > 0

    def data_tick(self, now: float) -> None:
        self.radio.tick(now, lambda _flow: self.next_hop is not None)

    def data_serve(self, now: float, slots: float) -> list[Transmission]:
        usable = self.radio.grant(slots)
        if usable <= 0:
            return []
        return self.radio.serve(now, usable, lambda _flow: self.next_hop)

    def data_next_hops(self, now: float) -> list[int]:
        return [] if self.next_hop is None else [self.next_hop]

    def data_receive(self, now: float, sender: int, burst: DataBurst) -> None:
        self.received_from.append(sender)
        self.radio.receive(now, sender, burst, is_destination=self.next_hop is None)

    def data_sent(self, now: float, tx: Transmission) -> None:
        self.radio.sent(now, tx)

    def data_link_failed(self, now: float, tx: Transmission) -> None:
        self.radio.link_failed(now, tx)


@dataclass(frozen=True)
class Outcome:
    """In-window figures of a run, per flow (flow id = its source node)."""

    generated: dict[int, int]
    delivered: dict[int, int]
    seconds: float
    packet_bits: int

    def pdr(self, flow: int | None = None) -> float:
        flows = list(self.generated) if flow is None else [flow]
        return sum(self.delivered[f] for f in flows) / sum(self.generated[f] for f in flows)

    def throughput_mbps(self, flow: int | None = None) -> float:
        flows = list(self.delivered) if flow is None else [flow]
        return sum(self.delivered[f] for f in flows) * self.packet_bits / self.seconds / 1e6


def run_channel(
    points: Sequence[tuple[float, float]],
    next_hops: Sequence[int | None],
    sources: dict[int, float],
    *,
    duration_s: float = 40.0,
    radio: RadioParams | None = None,
) -> Outcome:
    """Run the channel over static nodes at ``points`` (node 0 the BS) forwarding to
    ``next_hops``; ``sources`` maps each source node to its rate (Mbit/s). Packets generated
    in ``[WARMUP_S, duration_s - ttl)`` count, so every one of them has had its TTL."""
    params = radio or RadioParams()
    window = (WARMUP_S, duration_s - params.ttl_s)
    ledger = PacketLedger(window)
    nodes = [
        ChainNode(i, RadioLayer(i, params, ledger), hop, source=i in sources)
        for i, hop in enumerate(next_hops)
    ]
    channel = DataChannel(cast(Sequence[MeshNode], nodes), params, R_M)
    for node, rate in sources.items():
        nodes[node].radio.start_flow(0.0, node, rate)
        channel.add_source(node)
    positions = np.asarray(points, dtype=np.float64)
    alive = np.ones(len(points), dtype=bool)
    for k in range(1, round(duration_s / params.mac_frame_s) + 1):
        channel.frame(k * params.mac_frame_s, positions, alive)
    gen = {f: ledger.counts(f)[GENERATED] for f in sources}
    got = {f: ledger.counts(f)[DELIVERED] for f in sources}
    return Outcome(gen, got, window[1] - window[0], params.packet_bits)


def chain(hops: int) -> tuple[list[tuple[float, float]], list[int | None]]:
    """A straight chain of ``hops`` links: node ``k`` at ``k * SPACING_M``, forwarding to
    ``k - 1``; node 0 is the BS."""
    points = [(k * SPACING_M, 0.0) for k in range(hops + 1)]
    return points, [None, *range(hops)]


def chain_pdr(rate_mbps: float, hops: int = 8, **kw: object) -> Outcome:
    points, next_hops = chain(hops)
    return run_channel(points, next_hops, {hops: rate_mbps}, **kw)  # type: ignore[arg-type]


# --- capacity -------------------------------------------------------------------------------


def test_an_8_hop_chain_carries_3_mbps() -> None:
    assert chain_pdr(3.0).pdr() >= 0.95


def test_an_8_hop_chain_carries_most_of_3_5_mbps() -> None:
    assert chain_pdr(3.5).pdr() >= 0.85


def test_the_chain_capacity_is_about_a_colourings() -> None:
    # Offered far more than it can carry, the chain delivers about 88 / 3 slots a frame:
    # 3.5 Mbit/s (and not the 88 / 5 = 2.1 Mbit/s of a clique rule). The packets counted
    # are those generated in the window; their deliveries can spread over the window plus
    # the spread of their delays (at most the hold limit at the bottleneck), so the bound
    # has that much slack.
    out = chain_pdr(5.0)
    spread = (out.seconds + RadioParams().max_hold_s) / out.seconds
    assert 3.0 <= out.throughput_mbps() <= 88 / 3 * 12000 / FRAME_S / 1e6 * spread


def test_silent_bystanders_do_not_change_the_capacity() -> None:
    # Ten idle nodes 300 m off the line, between nodes k and k + 3 (1800 m apart): each is
    # within R of four chain nodes, so over all nodes they bring nodes three hops apart
    # within two hops of each other.
    points, next_hops = chain(8)
    base = run_channel(points, next_hops, {8: 5.0})
    extra = [((k + 1.5) * SPACING_M, side * 300.0) for k in range(5) for side in (1.0, -1.0)]
    for i, (x, y) in enumerate(extra):  # each is within R of k and k + 3
        k = i // 2
        for node in (k, k + 3):
            assert np.hypot(x - node * SPACING_M, y) <= R_M
    crowded = run_channel(points + extra, next_hops + [None] * len(extra), {8: 5.0})
    assert base.throughput_mbps() > 3.0
    assert abs(crowded.throughput_mbps() - base.throughput_mbps()) < 0.05 * base.throughput_mbps()


# --- overload -------------------------------------------------------------------------------


def test_offered_twice_its_capacity_the_chain_still_delivers_half_of_it() -> None:
    capacity = chain_pdr(5.0).throughput_mbps()  # saturated: what the chain can carry
    over = chain_pdr(2.0 * capacity)
    assert over.throughput_mbps() >= 0.5 * capacity


def test_pdr_falls_gradually_with_the_offered_rate() -> None:
    pdr = [chain_pdr(rate).pdr() for rate in (3.0, 4.0, 5.0, 7.0)]
    assert pdr == sorted(pdr, reverse=True)
    assert pdr[-1] >= 0.3  # 7 Mbit/s is twice the capacity: about half arrives


# A Relay route of the engine (C1, 50 UAVs, seed 1, 2 Mbit/s: its relays' circle centres,
# from the BS at the first point to the target UAV at the last). It folds: east along the
# BS's row, then back west, so six of its nodes conflict pairwise and its capacity is
# about 88 / 6 slots a frame, 1.8 Mbit/s, not a straight chain's 3.5.
FOLDED_ROUTE = [
    (3000, 200), (3129, 1050), (3557, 1153), (4293, 1244), (4245, 1550),
    (3685, 1974), (3161, 2056), (2809, 2136), (2494, 2759), (1960, 2901),
    (1560, 3086), (1299, 3452), (1421, 3891), (1499, 4445), (1550, 5050),
]  # fmt: skip


def folded_route(rate_mbps: float) -> Outcome:
    points = [(float(x), float(y)) for x, y in FOLDED_ROUTE]
    hops = len(points) - 1
    return run_channel(points, [None, *range(hops)], {hops: rate_mbps}, duration_s=60.0)


def test_an_overloaded_folded_route_degrades_gracefully() -> None:
    # Shares by demand alone queued at every node of the six-node bottleneck, each up to
    # the hold limit: 3 s in all, so every packet expired before the BS (PDR 0 at 2 Mbit/s).
    # Earliest deadline first across nodes lets the packets on their way pass.
    capacity = folded_route(5.0).throughput_mbps()
    assert 1.5 <= capacity <= 88 / 5 * 12000 / FRAME_S / 1e6
    assert folded_route(1.2).pdr() >= 0.99
    assert folded_route(2.0).pdr() >= 0.75
    assert folded_route(2.0 * capacity).throughput_mbps() >= 0.8 * capacity


# --- sharing --------------------------------------------------------------------------------


def test_two_flows_sharing_their_last_3_hops_each_get_about_half() -> None:
    # Nodes 1-3 lead to the BS; two branches of 3 nodes join at node 3 from either side
    # (6 hops each, the last 3 shared). Both offer more than the shared part can carry.
    points, next_hops = chain(3)
    for side in (1.0, -1.0):
        base = len(points)
        for j in range(3):
            points.append((3 * SPACING_M + SPACING_M * 0.6 * (j + 1), side * 480.0 * (j + 1)))
            next_hops.append(3 if j == 0 else base + j - 1)
    a, b = len(points) - 4, len(points) - 1
    out = run_channel(points, next_hops, {a: 4.0, b: 4.0})
    total = out.throughput_mbps()
    assert total > 2.5
    for flow in (a, b):
        assert out.throughput_mbps(flow) == pytest.approx(total / 2, rel=0.15)


# --- interference hops ----------------------------------------------------------------------


def test_interference_hops_is_used_by_the_channel() -> None:
    # One hop of interference: two colours along the chain, 89 / 2 slots a frame each;
    # three hops: four colours, 87 / 4. The channel must follow the setting.
    one = chain_pdr(5.0, radio=RadioParams(interference_hops=1)).throughput_mbps()
    two = chain_pdr(5.0).throughput_mbps()
    three = chain_pdr(5.0, radio=RadioParams(interference_hops=3)).throughput_mbps()
    assert one > 1.2 * two > 1.44 * three


def test_shares_by_node_follows_interference_hops() -> None:
    points, _ = chain(6)
    pos = np.asarray(points)
    backlog = {k: 500 for k in range(1, 7)}
    due = {k: [(0, 500)] for k in backlog}
    next_hops = {k: [k - 1] for k in backlog}
    alive = list(range(7))
    got = {
        h: shares_by_node(
            backlog, due, next_hops, pos, alive, R_M, RadioParams(interference_hops=h)
        )
        for h in (1, 2, 3)
    }
    # Every node saturated: a colouring with h + 1 colours leaves each about 1 / (h + 1).
    for h, shares in got.items():
        assert sum(shares.values()) == pytest.approx(6 * 91 / (h + 1), rel=0.2)
    assert sum(got[1].values()) > sum(got[2].values()) > sum(got[3].values())
