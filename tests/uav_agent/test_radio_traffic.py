"""CbrSource: exact packet counts, contiguous bursts. Worked by hand."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from uav_agent.radio.traffic import CbrSource


def test_first_bursts_at_2_mbps() -> None:
    # 1500 B at 2 Mbit/s: one packet every 6 ms, from 10.0 s.
    src = CbrSource(flow_id=4, rate_bps=2e6, packet_bytes=1500, ttl_s=3.0, start_s=10.0)
    assert src.interval_s == pytest.approx(0.006)
    assert src.generate(9.0) is None
    assert src.generate(10.0) is None  # packet 0 is generated at 10.0, not before it
    b = src.generate(10.05)  # 10.000, 10.006, ..., 10.048: 9 packets
    assert b is not None
    assert (b.flow_id, b.first_seq, b.count, b.gen_time_s, b.ttl_s) == (4, 0, 9, 10.0, 3.0)
    b = src.generate(10.1)  # 10.054 .. 10.096
    assert b is not None
    assert (b.first_seq, b.count, b.gen_time_s) == (9, 8, 10.054)
    assert (src.generated, src.next_seq) == (17, 17)
    assert src.generate(10.0) is None  # time going back yields nothing


def test_exact_count_over_3000_s_of_frames() -> None:
    # 500 000 packets: k * 0.006 < 3000 for k = 0 .. 499 999 (500000 * 0.006 == 3000.0).
    src = CbrSource(0, 2e6, 1500, 3.0, 0.0)
    total = 0
    seq = 0
    for i in range(1, 60_001):
        b = src.generate(i * 0.05)  # frame times from the index, as an engine should
        if b is not None:
            assert b.first_seq == seq
            seq += b.count
            total += b.count
    assert total == src.generated == 500_000


def test_first_seq_offset() -> None:
    src = CbrSource(1, 1e6, 15625, 3.0, 2.0, first_seq=40)  # one packet per 0.125 s
    b = src.generate(2.5)
    assert b is not None
    assert (b.first_seq, b.count, b.gen_time_s, b.interval_s) == (40, 4, 2.0, 0.125)
    assert (src.generated, src.next_seq) == (4, 44)


def test_invalid_source_rejected() -> None:
    with pytest.raises(ValueError):
        CbrSource(0, 0.0, 1500, 3.0, 0.0)
    with pytest.raises(ValueError):
        CbrSource(0, 1e6, 1500, 0.0, 0.0)


@given(
    rate=st.floats(1e5, 4e6),
    start=st.floats(0, 100),
    steps=st.lists(st.floats(0, 0.5), min_size=1, max_size=30),
)
def test_bursts_are_contiguous_and_in_their_interval(
    rate: float, start: float, steps: list[float]
) -> None:
    src = CbrSource(2, rate, 1500, 3.0, start)
    prev = start
    now = start
    seq = 0
    for dt in steps:
        now += dt
        b = src.generate(now)
        if b is not None:
            assert b.first_seq == seq
            seq += b.count
            for k in range(b.count):
                assert prev <= src.gen_time_s(b.first_seq + k) < now  # in [last now, now)
        prev = now
    assert src.generated == seq == src.due_before(now)
    assert src.gen_time_s(seq) >= now
