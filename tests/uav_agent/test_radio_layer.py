"""RadioLayer: traffic, expiry fates, slot credit, serving, links, conservation."""

from __future__ import annotations

import dataclasses
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uav_agent.radio.burst import DataBurst
from uav_agent.radio.layer import RadioLayer, RadioParams, Transmission
from uav_agent.radio.ledger import FATES, PacketLedger

WINDOW = (0.0, 100.0)


def layer(node_id: int = 0, **kw: float) -> RadioLayer:
    return RadioLayer(node_id, RadioParams(**kw), PacketLedger(WINDOW))  # type: ignore[arg-type]


def yes(_: int) -> bool:
    return True


def no(_: int) -> bool:
    return False


def test_params_defaults_and_derived() -> None:
    p = RadioParams()
    assert (p.channel_rate_mbps, p.packet_bytes, p.ttl_s, p.data_rate_mbps) == (
        11.0,
        1500,
        3.0,
        2.0,
    )
    assert (p.queue_limit_packets, p.interference_hops, p.min_control_slots) == (10000, 2, 1)
    assert (p.mac_retry_limit, p.mac_frame_s, p.active_link_window_s) == (3, 0.1, 2.0)
    assert p.slots_per_frame == pytest.approx(91.666666666667)
    assert p.slot_s == pytest.approx(12000 / 11e6)
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.ttl_s = 1.0  # type: ignore[misc]
    with pytest.raises(ValueError):
        RadioParams(mac_frame_s=0.0)


def test_tick_generates_and_expires_with_the_route_split() -> None:
    r = layer(max_hold_s=100.0)  # TTL expiry alone: no head drop for queueing 3.5 s
    r.start_flow(0.0, flow_id=0)  # 2 Mbit/s: a packet every 6 ms, deadlines 3.000, 3.006 ...
    r.tick(0.05, yes)  # gen 0.000 .. 0.048: 9 packets
    assert r.backlog() == 9
    assert r.ledger.counts(0)["generated"] == 9
    # At 3.027 the packets with deadline < 3.027 (gen 0.000 .. 0.024, 5) go, without a route.
    r.tick(3.027, no)
    c = r.ledger.counts(0)
    assert (c["generated"], c["no_route"], c["ttl"]) == (505, 5, 0)  # gen < 3.027: k <= 504
    # At 3.5, with a route: gen < 0.5 are dead (k <= 83: 84 packets), 79 more, as "ttl".
    r.tick(3.5, yes)
    c = r.ledger.counts(0)
    assert (c["generated"], c["no_route"], c["ttl"]) == (584, 5, 79)  # gen < 3.5: k <= 583
    assert r.backlog() == 584 - 84
    assert r.counters["data_packets_generated"] == 584
    assert r.counters["data_packets_ttl"] == 79
    assert r.flows() == [0]


def test_generation_tail_drop() -> None:
    r = layer(queue_limit_packets=5)
    r.start_flow(0.0, 3)
    r.tick(0.05, yes)
    c = r.ledger.counts(3)
    assert (c["generated"], c["queue"], r.backlog()) == (9, 4, 5)
    assert r.queue.drain()[0].first_seq == 0  # the oldest packets stayed


def test_restart_with_new_rate_continues_numbering() -> None:
    r = layer()
    r.start_flow(0.0, 1)
    r.start_flow(0.02, 1)  # same rate: nothing happens
    r.start_flow(0.05, 1, rate_mbps=1.0)  # 9 packets at 2 Mbit/s, then one per 12 ms
    r.tick(0.1, yes)  # 0.05, 0.062, 0.074, 0.086, 0.098: 5 more
    seqs = [b.first_seq + k for b in r.queue.drain() for k in range(b.count)]
    assert seqs == list(range(14))
    r.stop_flow(0.2, 1)
    assert r.flows() == []
    assert r.ledger.counts(1)["generated"] == 14 + 8  # 0.110, 0.122, ..., 0.194


def test_grant_carries_fractions() -> None:
    r = layer(mac_frame_s=0.05)
    assert [r.grant(0.4) for _ in range(5)] == [0, 0, 1, 0, 1]
    r = layer(mac_frame_s=0.05)
    # Credit 45.83 -> 45 (0.83 left), 46.67 -> 46, 46.5, 46.33, 46.17, 46.0: 275 in 6 frames.
    assert [r.grant(45.833333333333336) for _ in range(6)] == [45, 46, 46, 46, 46, 46]
    r = layer(mac_frame_s=0.05)
    assert r.grant(1000.0) == 91  # capped at 2 frames: floor(91.67)
    assert r.grant(0.0) == 0  # and the cap dropped the rest
    assert r.grant(-3.0) == 0


def test_serve_pops_edf_with_a_next_hop() -> None:
    r = layer(node_id=5)
    r.start_flow(0.0, 5)
    r.tick(0.05, yes)
    assert r.serve(0.05, 4, lambda f: None) == []
    assert r.backlog() == 9
    txs = r.serve(0.05, 4, lambda f: 7)
    assert txs == [Transmission(5, 7, DataBurst(5, 0, 4, 0.0, 0.006, 3.0))]
    assert r.backlog() == 5
    assert r.counters["data_slots_used"] == 4


def test_serve_joins_what_continues_and_keeps_flows_apart() -> None:
    relay = layer(node_id=1)
    b = DataBurst(0, 0, 10, 0.0, 0.25, 3.0, hops=1)
    first, second = b.split(4)
    assert first is not None and second is not None
    relay.receive(0.1, 0, second, is_destination=False)  # out of order, two frames
    relay.receive(0.1, 0, first, is_destination=False)
    relay.receive(0.1, 9, DataBurst(9, 0, 2, 0.1, 2.0, 3.0), is_destination=False)
    assert relay.backlog() == 12
    # Flow 0: bursts with heads due 3.0 (seq 0..3) and 4.0 (seq 4..9); flow 9: due 3.1.
    # Burst-granular EDF serves each burst whole, most urgent head first.
    txs = relay.serve(0.2, 20, lambda f: 2)
    assert [(t.burst.flow_id, t.burst.first_seq, t.burst.count) for t in txs] == [
        (0, 0, 4),
        (9, 0, 2),
        (0, 4, 6),
    ]
    # Hops as received (one more than sent by node 0 or 9); the next receiver adds its own.
    assert [t.burst.hops for t in txs] == [2, 1, 2]
    assert all(t.sender == 1 and t.next_hop == 2 for t in txs)


def test_serve_drops_stale_packets_first() -> None:
    r = layer(max_hold_s=100.0)
    r.receive(0.0, 3, DataBurst(4, 0, 3, 0.0, 1.0, 1.0), is_destination=False)  # due 1, 2, 3
    txs = r.serve(2.5, 10, lambda f: 8)
    assert [t.burst.first_seq for t in txs] == [2]
    assert r.ledger.counts(4)["ttl"] == 2


def test_receive_sent_link_failed_and_peers() -> None:
    bs = layer(node_id=0)
    bs.receive(2.0, 3, DataBurst(1, 0, 4, 1.0, 0.25, 3.0, hops=2), is_destination=True)
    c = bs.ledger.counts(1)
    assert (c["delivered"], bs.backlog()) == (4, 0)
    assert bs.ledger.hops_mean(1) == 3.0  # two hops so far + the last one
    assert bs.ledger.delay_mean_s(1) == 0.625  # delays 1.0, 0.75, 0.5, 0.25

    relay = layer(node_id=3)
    relay.receive(1.0, 4, DataBurst(1, 10, 2, 0.5, 0.25, 3.0), is_destination=False)
    tx = Transmission(3, 0, DataBurst(1, 10, 2, 0.5, 0.25, 3.0, hops=1))
    relay.sent(2.0, tx)
    assert relay.counters["data_packets_sent"] == 2
    assert relay.counters["data_bytes_sent"] == 3000
    relay.link_failed(2.5, Transmission(3, 6, DataBurst(1, 12, 5, 1.0, 0.25, 3.0)))
    assert relay.ledger.counts(1)["link"] == 5
    assert relay.counters["link_failures"] == 1
    assert relay.counters["data_packets_link"] == 5
    assert relay.active_peers(3.0) == frozenset({4, 0})  # 3.0 - 1.0 = 2.0: still in
    assert relay.active_peers(3.5) == frozenset({0})
    assert relay.active_peers(4.1) == frozenset()  # failed link 6 never counted


def test_flush_settles_in_flight() -> None:
    r = layer()
    r.start_flow(0.0, 2)
    r.tick(1.0, yes)  # k * 0.006 < 1: 167 packets
    r.flush(1.0)
    c = r.ledger.counts(2)
    assert (c["generated"], c["in_flight"], r.backlog()) == (167, 167, 0)


# --- conservation over random runs of a 3-node chain: 0 -> 1 -> 2 (destination) --------

# 15625 B at 1 Mbit/s: one packet per 0.125 s exactly; dyadic steps keep every time exact.
CHAIN = RadioParams(packet_bytes=15625, data_rate_mbps=1.0, ttl_s=1.0, queue_limit_packets=12)

step_st = st.tuples(
    st.sampled_from([0.0625, 0.125, 0.5]),  # dt
    st.booleans(),  # node 0 has a route
    st.booleans(),  # node 1 has a route
    st.integers(0, 6),  # slots at node 0
    st.integers(0, 6),  # slots at node 1
    st.lists(st.booleans(), min_size=8, max_size=8),  # acknowledged, per transmission
)


@dataclasses.dataclass(frozen=True)
class Routing:
    """A node's routing as the radio sees it: every flow routed to ``hop``, or none."""

    up: bool
    hop: int

    def has_route(self, _: int) -> bool:
        return self.up

    def next_hop(self, _: int) -> int | None:
        return self.hop if self.up else None


@settings(max_examples=150, deadline=None)
@given(steps=st.lists(step_st, max_size=40), source_1=st.booleans())
def test_every_packet_has_exactly_one_fate(
    steps: list[tuple[float, bool, bool, int, int, list[bool]]], source_1: bool
) -> None:
    window = (0.5, 3.0)
    nodes = [RadioLayer(i, CHAIN, PacketLedger(window)) for i in range(3)]
    nodes[0].start_flow(0.0, 0)
    if source_1:
        nodes[1].start_flow(0.25, 1, rate_mbps=2.0)

    def generated(window_only: bool) -> dict[int, int]:
        out: dict[int, int] = {}
        for n in nodes:
            for f in n.ledger.flows():
                out[f] = out.get(f, 0) + n.ledger.counts(f, window_only)["generated"]
        return out

    def settled(f: int) -> int:
        return sum(n.ledger.counts(f, False)[fate] for n in nodes for fate in FATES)

    now = 0.0
    for dt, route0, route1, slots0, slots1, acks in steps:
        now += dt
        for i, route, slots in ((0, route0, slots0), (1, route1, slots1)):
            hop = i + 1
            nodes[i].tick(now, Routing(route, hop).has_route)
            txs = nodes[i].serve(now, slots, Routing(route, hop).next_hop)
            assert sum(t.burst.count for t in txs) <= slots
            for tx, ack in zip(txs, acks * 4, strict=False):
                assert tx.burst.first_deadline_s >= now  # nothing stale is sent
                if ack:
                    nodes[i].sent(now, tx)
                    nodes[hop].receive(now, i, tx.burst, is_destination=hop == 2)
                else:
                    nodes[i].link_failed(now, tx)
        # While running: generated = settled + queued, for every flow.
        for f, g in generated(False).items():
            assert g == settled(f) + sum(n.queue.packets_of(f) for n in nodes)
    for n in nodes:
        n.flush(now)
    merged = PacketLedger(window)
    for n in nodes:
        merged.merge(n.ledger)
    for f in merged.flows():
        for window_only in (True, False):
            c = merged.counts(f, window_only)
            assert c["generated"] == sum(c[fate] for fate in FATES)
    assert nodes[2].backlog() == 0
    gen0 = merged.counts(0, False)["generated"]
    assert gen0 == math.ceil(now / 0.125)  # k * 0.125 < now, all exact
