"""DataBurst: packet-level queries, split and join. Expected values are worked by hand."""

from __future__ import annotations

import dataclasses
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from uav_agent.radio.burst import DataBurst

# Gen times 1.0, 1.25, 1.5, 1.75, 2.0 (seq 10..14); deadlines 4.0 .. 5.0. All dyadic: exact.
B = DataBurst(flow_id=1, first_seq=10, count=5, gen_time_s=1.0, interval_s=0.25, ttl_s=3.0)


def test_packet_times_and_last_seq() -> None:
    assert [B.gen_time_at(k) for k in range(5)] == [1.0, 1.25, 1.5, 1.75, 2.0]
    assert B.deadline_s(4) == 5.0
    assert B.last_seq == 14
    assert B.last_gen_time_s == 2.0


def test_count_generated_before_is_half_open() -> None:
    assert B.count_generated_before(1.0) == 0  # generated at exactly t: not before it
    assert B.count_generated_before(1.5) == 2
    assert B.count_generated_before(1.5000001) == 3
    assert B.count_generated_before(2.0) == 4
    assert B.count_generated_before(2.01) == 5
    assert B.count_generated_before(-1e300) == 0
    assert B.count_generated_before(1e300) == 5


def test_deadline_counts() -> None:
    assert B.expired_count(4.5) == 2  # 4.0, 4.25 < 4.5
    assert B.count_deadline_at_most(4.5) == 3  # and 4.5 itself
    assert B.count_deadline_at_most(4.49) == 2
    assert B.count_deadline_at_most(3.9) == 0
    assert B.count_deadline_at_most(5.0) == 5
    zero = DataBurst(2, 0, 3, 1.0, 0.0, 2.0)  # three packets at once, all due at 3.0
    assert zero.count_deadline_at_most(3.0) == 3
    assert zero.count_deadline_at_most(2.9) == 0
    assert zero.count_generated_before(1.0) == 0
    assert zero.count_generated_before(1.1) == 3


def test_join_undoes_split() -> None:
    head, tail = B.split(2)
    assert head is not None and tail is not None
    assert (head.first_seq, head.count, tail.first_seq, tail.count) == (10, 2, 12, 3)
    assert tail.gen_time_s == 1.5
    assert head.join(tail) == B


def test_join_refuses_what_does_not_continue() -> None:
    head, tail = B.split(2)
    assert head is not None and tail is not None
    assert tail.join(head) is None  # wrong order
    assert head.join(tail.hopped()) is None  # different hop count
    assert head.join(DataBurst(2, 12, 3, 1.5, 0.25, 3.0)) is None  # another flow
    assert head.join(DataBurst(1, 13, 3, 1.75, 0.25, 3.0)) is None  # a gap in seq
    assert head.join(DataBurst(1, 12, 3, 1.6, 0.25, 3.0)) is None  # off the timeline


@given(
    count=st.integers(1, 200),
    k=st.integers(-5, 205),
    gen=st.floats(0, 3000, allow_nan=False),
    interval=st.floats(0, 0.1, allow_nan=False),
)
def test_split_conserves_packets(count: int, k: int, gen: float, interval: float) -> None:
    b = DataBurst(3, 7, count, gen, interval, 3.0, hops=2)
    head, tail = b.split(k)
    parts = [p for p in (head, tail) if p is not None]
    assert sum(p.count for p in parts) == count
    seqs = [p.first_seq + i for p in parts for i in range(p.count)]
    assert seqs == list(range(7, 7 + count))
    assert all(p.hops == 2 and p.flow_id == 3 for p in parts)


@given(
    count=st.integers(1, 300),
    gen=st.floats(0, 3000, allow_nan=False),
    interval=st.floats(1e-4, 0.1, allow_nan=False),
    t=st.floats(-10, 3100, allow_nan=False),
)
def test_count_generated_before_matches_brute_force(
    count: int, gen: float, interval: float, t: float
) -> None:
    b = DataBurst(0, 0, count, gen, interval, 3.0)
    assert b.count_generated_before(t) == sum(b.gen_time_at(k) < t for k in range(count))
    d = t + 3.0
    assert b.count_deadline_at_most(d) == sum(b.deadline_s(k) <= d for k in range(count))


def test_invalid_burst_rejected() -> None:
    with pytest.raises(ValueError):
        DataBurst(0, 0, 0, 0.0, 0.1, 3.0)


@given(
    count=st.integers(2, 500),
    k=st.integers(1, 499),
    hops=st.integers(0, 20),
)
def test_derived_bursts_equal_checked_ones(count: int, k: int, hops: int) -> None:
    """hopped, split and join build their bursts without the constructor's check: the values
    are the checked constructor's, field for field, and as immutable."""
    k = min(k, count - 1)
    b = DataBurst(3, 40, count, 12.5, 0.004, 3.0, hops)
    assert b.hopped() == DataBurst(3, 40, count, 12.5, 0.004, 3.0, hops + 1)
    head, tail = b.split(k)
    assert head == DataBurst(3, 40, k, 12.5, 0.004, 3.0, hops)
    assert tail == DataBurst(3, 40 + k, count - k, 12.5 + k * 0.004, 0.004, 3.0, hops)
    assert head.join(tail) == DataBurst(3, 40, count, 12.5, 0.004, 3.0, hops)
    for derived in (b.hopped(), head, tail):
        assert type(derived) is DataBurst and hash(derived) == hash(DataBurst(*_fields(derived)))
        with pytest.raises(dataclasses.FrozenInstanceError):
            derived.count = 1  # type: ignore[misc]


def _fields(b: DataBurst) -> tuple[Any, ...]:
    return tuple(getattr(b, f.name) for f in dataclasses.fields(b))
