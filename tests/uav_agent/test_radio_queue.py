"""TxQueue: EDF at packet granularity over bursts, tail drop, expiry. Worked by hand."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uav_agent.radio.burst import DataBurst
from uav_agent.radio.queue import TxQueue


def packets(bursts: list[DataBurst]) -> list[tuple[float, int, int]]:
    """Every packet as its EDF key (deadline, flow, seq), in list order."""
    return [(b.deadline_s(k), b.flow_id, b.first_seq + k) for b in bursts for k in range(b.count)]


def keyed(bursts: list[DataBurst]) -> list[tuple[float, int, int, int]]:
    """Every packet as (deadline, flow, seq, hops), in list order."""
    return [(d, f, s, b.hops) for b in bursts for d, f, s in packets([b])]


def always(_: int) -> bool:
    return True


def test_push_counts_and_tail_drop() -> None:
    q = TxQueue(limit_packets=10, packet_exact=True)
    assert q.push(DataBurst(1, 0, 6, 0.0, 1.0, 10.0)) is None
    refused = q.push(DataBurst(2, 100, 7, 0.0, 1.0, 10.0))
    # 4 fit; the 3 newest (seq 104..106, gen 4.0) are refused.
    assert refused == DataBurst(2, 104, 3, 4.0, 1.0, 10.0)
    assert (len(q), q.bursts(), q.packets_of(1), q.packets_of(2), q.packets_of(3)) == (
        10,
        2,
        6,
        4,
        0,
    )
    full = DataBurst(3, 0, 2, 0.0, 1.0, 10.0)
    assert q.push(full) is full
    assert q.flows() == [1, 2]


def test_expire_removes_only_packets_past_deadline() -> None:
    q = TxQueue(100, packet_exact=True)
    q.push(DataBurst(1, 0, 5, 0.0, 1.0, 3.0))  # deadlines 3, 4, 5, 6, 7
    q.push(DataBurst(2, 0, 1, 10.0, 1.0, 3.0))  # deadline 13
    assert q.next_deadline() == 3.0
    assert q.expire(3.0) == []  # deadline 3 is not < 3
    assert q.expire(5.0) == [DataBurst(1, 0, 2, 0.0, 1.0, 3.0)]
    assert (len(q), q.packets_of(1), q.next_deadline()) == (4, 3, 5.0)
    assert q.expire(100.0) == [
        DataBurst(1, 2, 3, 2.0, 1.0, 3.0),
        DataBurst(2, 0, 1, 10.0, 1.0, 3.0),
    ]
    assert (len(q), q.bursts(), q.next_deadline()) == (0, 0, None)


def test_pop_interleaves_two_flows_packet_by_packet() -> None:
    q = TxQueue(100, packet_exact=True)
    q.push(DataBurst(1, 0, 3, 0.0, 2.0, 10.0))  # deadlines 10, 12, 14
    q.push(DataBurst(2, 0, 3, 1.0, 2.0, 10.0))  # deadlines 11, 13, 15
    out = q.pop(4, always)
    assert packets(out) == [(10.0, 1, 0), (11.0, 2, 0), (12.0, 1, 1), (13.0, 2, 1)]
    assert [b.count for b in out] == [1, 1, 1, 1]
    assert packets(q.drain()) == [(14.0, 1, 2), (15.0, 2, 2)]


def test_pop_takes_runs_up_to_the_rival_head() -> None:
    q = TxQueue(100, packet_exact=True)
    q.push(DataBurst(1, 0, 5, 0.0, 1.0, 10.0))  # deadlines 10 .. 14
    q.push(DataBurst(2, 0, 2, 2.5, 1.0, 10.0))  # deadlines 12.5, 13.5
    out = q.pop(10, always)
    assert [(b.flow_id, b.first_seq, b.count) for b in out] == [
        (1, 0, 3),
        (2, 0, 1),
        (1, 3, 1),
        (2, 1, 1),
        (1, 4, 1),
    ]
    assert len(q) == 0


def test_ties_broken_by_flow_then_seq() -> None:
    q = TxQueue(100, packet_exact=True)
    q.push(DataBurst(2, 0, 2, 0.0, 1.0, 5.0))  # deadlines 5, 6
    q.push(DataBurst(1, 0, 2, 0.0, 1.0, 5.0))  # the same deadlines, lower flow id
    assert [(k[1], k[2]) for k in packets(q.pop(4, always))] == [(1, 0), (2, 0), (1, 1), (2, 1)]
    # Within one flow, two bursts tying on the deadline: the lower seq first.
    q.push(DataBurst(3, 10, 1, 0.0, 0.0, 5.0))
    q.push(DataBurst(3, 4, 3, 0.0, 0.0, 5.0))  # three packets at once, all due at 5
    assert [k[2] for k in packets(q.pop(4, always))] == [4, 5, 6, 10]


def test_pop_leaves_ineligible_flows_untouched() -> None:
    q = TxQueue(100, packet_exact=True)
    b2 = DataBurst(2, 0, 4, 0.0, 1.0, 3.0)  # more urgent, but no next hop
    q.push(b2)
    q.push(DataBurst(5, 0, 4, 1.0, 1.0, 3.0))
    asked: list[int] = []

    def eligible(f: int) -> bool:
        asked.append(f)
        return f != 2

    out = q.pop(3, eligible)
    assert out == [DataBurst(5, 0, 3, 1.0, 1.0, 3.0)]
    assert asked == [2, 5]  # one call per queued flow
    assert (q.packets_of(2), q.packets_of(5), q.bursts()) == (4, 1, 2)
    assert q.pop(10, lambda f: False) == []
    assert q.pop(0, always) == []
    assert q.drain()[0] is b2  # the very same object: never split


def test_pop_with_nothing_eligible_or_empty() -> None:
    q = TxQueue(5, packet_exact=True)
    assert q.pop(3, always) == []
    assert q.drain() == []


burst_st = st.builds(
    DataBurst,
    flow_id=st.integers(0, 3),
    first_seq=st.integers(0, 50),
    count=st.integers(1, 12),
    # Dyadic times keep every deadline exact, so the brute-force order is unambiguous.
    gen_time_s=st.integers(0, 40).map(lambda i: i / 4),
    interval_s=st.sampled_from([0.0, 0.25, 0.5, 1.0]),
    ttl_s=st.sampled_from([1.0, 2.0, 4.0]),
    hops=st.integers(0, 2),
)


@settings(max_examples=200, deadline=None)
@given(
    bursts=st.lists(burst_st, max_size=12),
    limit=st.integers(0, 60),
    pops=st.lists(st.tuples(st.integers(0, 15), st.frozensets(st.integers(0, 3))), max_size=6),
    expire_at=st.integers(0, 60).map(lambda i: i / 4),
)
def test_edf_pop_never_creates_or_loses_packets(
    bursts: list[DataBurst],
    limit: int,
    pops: list[tuple[int, frozenset[int]]],
    expire_at: float,
) -> None:
    q = TxQueue(limit, packet_exact=True)
    queued: list[tuple[float, int, int, int]] = []  # (deadline, flow, seq, hops)
    refused = 0
    for b in bursts:
        r = q.push(b)
        kept = b.count - (r.count if r is not None else 0)
        refused += b.count - kept
        queued += keyed([b])[:kept]
    assert len(q) == len(queued) == sum(b.count for b in bursts) - refused <= limit
    for n, flows in pops:
        out = q.pop(n, lambda f, flows=flows: f in flows)  # type: ignore[misc]
        got = [
            (b.deadline_s(k), b.flow_id, b.first_seq + k, b.hops)
            for b in out
            for k in range(b.count)
        ]
        # Exactly the n most urgent eligible packets, in EDF order.
        eligible = sorted((p for p in queued if p[1] in flows), key=lambda p: p[:3])
        assert [p[:3] for p in got] == [p[:3] for p in eligible[:n]]
        for p in got:
            queued.remove(p)
        assert len(q) == len(queued)
        assert sum(q.packets_of(f) for f in range(4)) == len(queued)
    dead = q.expire(expire_at)
    got = [
        (b.deadline_s(k), b.flow_id, b.first_seq + k, b.hops) for b in dead for k in range(b.count)
    ]
    assert sorted(got) == sorted(p for p in queued if p[0] < expire_at)
    rest = q.drain()
    left = [
        (b.deadline_s(k), b.flow_id, b.first_seq + k, b.hops) for b in rest for k in range(b.count)
    ]
    assert sorted(got + left) == sorted(queued)
    assert (len(q), q.bursts()) == (0, 0)


def test_default_pop_serves_bursts_whole_when_all_fit_and_exact_edf_otherwise() -> None:
    def fresh() -> TxQueue:
        q = TxQueue(100)
        q.push(DataBurst(1, 0, 4, 0.0, 1.0, 3.0))  # deadlines 3, 4, 5, 6
        q.push(DataBurst(2, 0, 4, 0.5, 1.0, 3.0))  # deadlines 3.5, 4.5, 5.5, 6.5
        return q

    # Slots for all 8: which packets leave does not depend on the order, bursts stay whole.
    q = fresh()
    assert q.pop(8, always) == [
        DataBurst(1, 0, 4, 0.0, 1.0, 3.0),
        DataBurst(2, 0, 4, 0.5, 1.0, 3.0),
    ]
    # Slots for 6 of 8: exact EDF picks the 6 earliest deadlines, alternating flows (whole
    # bursts would have sent flow 1's four and two of flow 2's).
    q = fresh()
    out = q.pop(6, always)
    assert packets(out) == [
        (3.0, 1, 0),
        (3.5, 2, 0),
        (4.0, 1, 1),
        (4.5, 2, 1),
        (5.0, 1, 2),
        (5.5, 2, 2),
    ]
    assert packets(q.peek()) == [(6.0, 1, 3), (6.5, 2, 3)]
    assert len(q) == 2


def test_drop_held_takes_heads_queued_too_long() -> None:
    q = TxQueue(100)
    q.push(DataBurst(1, 0, 4, 0.0, 1.0, 30.0), now=1.0)
    q.push(DataBurst(1, 4, 2, 4.0, 1.0, 30.0), now=2.0)
    q.push(DataBurst(2, 0, 3, 0.0, 1.0, 30.0), now=1.6)
    assert q.drop_held(1.5, 0.5) == []  # arrived at 1.0: not before 1.5 - 0.5
    assert q.drop_held(2.05, 0.5) == [DataBurst(1, 0, 4, 0.0, 1.0, 30.0)]
    assert (len(q), q.packets_of(1), q.packets_of(2)) == (5, 2, 3)
    # A split tail keeps its arrival time: serving 1 of flow 2 leaves 2 that arrived at 1.6.
    assert packets(q.pop(1, lambda f: f == 2)) == [(30.0, 2, 0)]
    assert q.drop_held(2.2, 0.5) == [DataBurst(2, 1, 2, 1.0, 1.0, 30.0)]
    assert q.drop_held(10.0, 0.5) == [DataBurst(1, 4, 2, 4.0, 1.0, 30.0)]
    assert len(q) == 0


# --- the demand split by deadline class -----------------------------------------------------


@settings(max_examples=200, deadline=None)
@given(
    bursts=st.lists(
        st.tuples(
            st.integers(1, 4),  # flow
            st.integers(1, 40),  # count
            st.floats(0.0, 50.0),  # generation time
            st.sampled_from([0.0, 0.006, 0.01, 0.0437, 0.1, 0.35]),  # interval
        ),
        max_size=6,
    ),
    class_s=st.sampled_from([0.05, 0.1, 0.3]),
)
def test_due_split_counts_each_packet_in_its_deadline_class(
    bursts: list[tuple[int, int, float, float]], class_s: float
) -> None:
    q = TxQueue(10_000)
    expected: dict[int, int] = {}
    seqs: dict[int, int] = {}
    for flow, count, gen, interval in bursts:
        first = seqs.get(flow, 0)
        seqs[flow] = first + count
        burst = DataBurst(flow, first, count, gen, interval, 3.0)
        assert q.push(burst) is None
        for k in range(count):
            c = math.floor(burst.deadline_s(k) / class_s)
            expected[c] = expected.get(c, 0) + 1
    split = q.due_split(class_s)
    assert split == sorted(expected.items())
    assert sum(n for _, n in split) == len(q)


def test_due_split_refuses_a_class_width_of_zero() -> None:
    with pytest.raises(ValueError, match="class_s"):
        TxQueue(10).due_split(0.0)
