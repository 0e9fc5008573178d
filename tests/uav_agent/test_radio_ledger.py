"""PacketLedger: fates, window edges, delay statistics, merge, JSON. Worked by hand."""

from __future__ import annotations

import json
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from uav_agent.radio.burst import DataBurst
from uav_agent.radio.ledger import (
    DELIVERED,
    FATES,
    IN_FLIGHT,
    LINK,
    NO_ROUTE,
    QUEUE,
    TTL,
    PacketLedger,
)


def test_window_edges_survive_rounding() -> None:
    # 2 Mbit/s from 100 s: packet 150 000 is at 1000 s in real arithmetic. Its float time
    # differs by representation (source burst vs a chain of splits); it is in either way.
    gen0 = 100.0 + 149_990 * 0.006
    led = PacketLedger((1000.0, 3000.0))
    b = DataBurst(0, 149_990, 20, gen0, 0.006, 3.0)
    led.generated(b)
    rest: DataBurst | None = b
    while rest is not None:
        one, rest = rest.split(1)
        assert one is not None
        led.settle(TTL, one, 1003.5)
    c = led.counts(0)
    assert c["generated"] == c["ttl"] == 10  # packets 150 000 .. 150 009


def test_fate_names() -> None:
    assert FATES == ("delivered", "ttl", "no_route", "queue", "link", "in_flight")
    assert (DELIVERED, TTL, NO_ROUTE, QUEUE, LINK, IN_FLIGHT) == FATES


def test_window_edges_are_exact() -> None:
    led = PacketLedger((10.0, 20.0))
    # Gen times 9.0, 9.5, ..., 21.0 (25 packets); in [10, 20): 10.0 .. 19.5, 20 packets.
    b = DataBurst(3, 0, 25, 9.0, 0.5, 3.0)
    led.generated(b)
    assert led.counts(3) == {"generated": 20, **dict.fromkeys(FATES, 0)}
    assert led.counts(3, window=False)["generated"] == 25
    head, tail = b.split(2)  # 9.0, 9.5 | 10.0 ...
    assert head is not None and tail is not None
    led.settle(TTL, head, 12.0)
    led.settle(NO_ROUTE, tail, 13.0)
    assert led.counts(3)["ttl"] == 0 and led.counts(3)["no_route"] == 20
    assert led.counts(3, window=False)["ttl"] == 2
    # A packet at exactly the end is out, at exactly the start is in.
    assert led.counts(9) == {"generated": 0, **dict.fromkeys(FATES, 0)}
    led.generated(DataBurst(9, 0, 1, 20.0, 0.0, 3.0))
    led.generated(DataBurst(9, 1, 1, 10.0, 0.0, 3.0))
    assert led.counts(9)["generated"] == 1
    assert led.flows() == [3, 9]


def test_delay_statistics() -> None:
    led = PacketLedger((0.0, 100.0), delay_bin_s=0.25, max_delay_s=10.0)
    # Gen 1.0, 1.25, 1.5, 1.75, delivered at 2.0: delays 1.0, 0.75, 0.5, 0.25, 2 hops.
    led.settle(DELIVERED, DataBurst(1, 0, 4, 1.0, 0.25, 3.0, hops=2), 2.0)
    assert led.delay_mean_s(1) == 0.625
    # Bins of 0.25 s: delay d is in bin floor(d / 0.25); upper edges 0.5, 0.75, 1.0, 1.25.
    assert led.delay_quantile_s(0.0, 1) == 0.5  # nearest rank, at least one packet
    assert led.delay_quantile_s(0.25, 1) == 0.5
    assert led.delay_quantile_s(0.5, 1) == 0.75
    assert led.delay_quantile_s(0.51, 1) == 1.0
    assert led.delay_quantile_s(1.0, 1) == 1.25
    # Flow 2: two packets of 3 hops, delays 12 s (past max_delay_s: last bin) and 0.1 s.
    led.settle(DELIVERED, DataBurst(2, 0, 2, 0.0, 11.9, 3.0, hops=3), 12.0)
    assert led.delay_mean_s(2) == pytest.approx(6.05)
    assert led.delay_quantile_s(1.0, 2) == 10.0
    assert led.delay_quantile_s(0.5, 2) == 0.25
    # Pooled: 6 packets, delays 0.1 0.25 0.5 0.75 1.0 12.
    assert led.delay_mean_s() == pytest.approx((2.5 + 12.1) / 6)
    assert led.delay_quantile_s(0.5) == 0.75
    assert led.hops_mean(1) == 2.0
    assert led.hops_mean() == pytest.approx((4 * 2 + 2 * 3) / 6)
    assert led.hops_histogram() == {2: 4, 3: 2}


def test_delay_nan_when_nothing_delivered() -> None:
    led = PacketLedger((0.0, 10.0))
    assert math.isnan(led.delay_mean_s())
    assert math.isnan(led.delay_quantile_s(0.5))
    assert math.isnan(led.hops_mean(4))
    assert math.isnan(led.pdr())
    # Delivered outside the window: counted in total, not in the delay statistics.
    led.settle(DELIVERED, DataBurst(4, 0, 3, 11.0, 0.1, 3.0, hops=1), 12.0)
    assert led.counts(4, window=False)["delivered"] == 3
    assert math.isnan(led.delay_mean_s(4))


def test_default_bins_and_pdr() -> None:
    led = PacketLedger((0.0, 10.0))
    assert led.bins == 10_000  # 10 s of 1 ms bins
    led.generated(DataBurst(0, 0, 8, 1.0, 0.125, 3.0))
    led.settle(DELIVERED, DataBurst(0, 0, 6, 1.0, 0.125, 3.0, hops=1), 1.0 + 0.0625)
    led.settle(LINK, DataBurst(0, 6, 2, 1.75, 0.125, 3.0), 2.0)
    assert led.pdr(0) == 0.75
    assert led.totals() == {**dict.fromkeys(FATES, 0), "generated": 8, "delivered": 6, "link": 2}
    with pytest.raises(ValueError):
        led.delay_quantile_s(1.5)


def test_unknown_fate_rejected() -> None:
    with pytest.raises(ValueError):
        PacketLedger((0.0, 1.0)).settle("lost", DataBurst(0, 0, 1, 0.0, 0.0, 1.0), 0.5)
    with pytest.raises(ValueError):
        PacketLedger((2.0, 1.0))


def test_merge_adds_and_checks_windows() -> None:
    a = PacketLedger((0.0, 10.0), delay_bin_s=0.5)
    b = PacketLedger((0.0, 10.0), delay_bin_s=0.5)
    a.generated(DataBurst(1, 0, 4, 0.0, 1.0, 3.0))
    b.settle(DELIVERED, DataBurst(1, 0, 2, 0.0, 1.0, 3.0, hops=2), 1.5)  # delays 1.5, 0.5
    b.settle(TTL, DataBurst(1, 2, 2, 2.0, 1.0, 3.0), 6.0)
    b.settle(QUEUE, DataBurst(7, 0, 1, 5.0, 1.0, 3.0), 5.0)
    a.merge(b)
    assert a.counts(1) == {**dict.fromkeys(FATES, 0), "generated": 4, "delivered": 2, "ttl": 2}
    assert a.counts(7)["queue"] == 1
    assert a.delay_mean_s(1) == 1.0
    assert a.delay_quantile_s(1.0) == 2.0
    with pytest.raises(ValueError):
        a.merge(PacketLedger((0.0, 11.0), delay_bin_s=0.5))
    with pytest.raises(ValueError):
        a.merge(PacketLedger((0.0, 10.0)))


def test_json_round_trip() -> None:
    led = PacketLedger((1.0, 9.0), delay_bin_s=0.01, max_delay_s=5.0)
    led.generated(DataBurst(2, 0, 100, 0.0, 0.1, 3.0))
    led.settle(DELIVERED, DataBurst(2, 10, 50, 1.0, 0.1, 3.0, hops=4), 7.0)
    led.settle(IN_FLIGHT, DataBurst(2, 60, 40, 6.0, 0.1, 3.0), 10.0)
    d = json.loads(json.dumps(led.to_dict()))
    back = PacketLedger.from_dict(d)
    assert back.to_dict() == led.to_dict()
    assert back.counts(2) == led.counts(2)
    assert back.delay_mean_s() == led.delay_mean_s()
    assert back.delay_quantile_s(0.9) == led.delay_quantile_s(0.9)
    assert back.hops_histogram() == {4: 50}


@given(
    count=st.integers(1, 400),
    gen=st.integers(0, 80).map(lambda i: i / 8),
    interval=st.sampled_from([0.0, 0.125, 0.25, 1.0]),
    cuts=st.lists(st.integers(1, 399), max_size=6),
    fates=st.lists(st.sampled_from(FATES), min_size=7, max_size=7),
    start=st.integers(0, 100).map(lambda i: i / 8),
    length=st.integers(0, 100).map(lambda i: i / 8),
)
def test_split_settle_conserves_window_counts(
    count: int,
    gen: float,
    interval: float,
    cuts: list[int],
    fates: list[str],
    start: float,
    length: float,
) -> None:
    led = PacketLedger((start, start + length))
    burst = DataBurst(5, 0, count, gen, interval, 3.0, hops=1)
    led.generated(burst)
    rest: DataBurst | None = burst
    pieces = []
    for cut in sorted(cuts):
        if rest is None:
            break
        head, rest = rest.split(cut - (rest.first_seq - burst.first_seq))
        if head is not None:
            pieces.append(head)
    if rest is not None:
        pieces.append(rest)
    for piece, fate in zip(pieces, fates, strict=False):
        led.settle(fate, piece, gen + 1.0)
    for piece in pieces[len(fates) :]:
        led.settle(IN_FLIGHT, piece, gen + 1.0)
    for window in (True, False):
        c = led.counts(5, window)
        assert c["generated"] == sum(c[f] for f in FATES)
    expected = sum(start <= burst.gen_time_at(k) < start + length for k in range(count))
    assert led.counts(5)["generated"] == expected


def test_large_and_small_bursts_bin_alike() -> None:
    # 100 packets, 0.01 s apart from 1.0, delivered at 3.0: delays 2.0 down to 1.01, every
    # one on a 1 ms bin edge. Settled whole (numpy path) or split one packet at a time (loop
    # path, and each split re-bases the generation time: rounding piles up), the same bins.
    whole = PacketLedger((0.0, 10.0))
    single = PacketLedger((0.0, 10.0))
    b = DataBurst(0, 0, 100, 1.0, 0.01, 3.0, hops=2)
    whole.settle(DELIVERED, b, 3.0)
    rest: DataBurst | None = b
    while rest is not None:
        one, rest = rest.split(1)
        assert one is not None
        single.settle(DELIVERED, one, 3.0)
    assert whole.delay_mean_s() == pytest.approx(1.505)
    assert single.delay_mean_s() == pytest.approx(whole.delay_mean_s(), abs=1e-12)
    for q in (0.0, 0.1, 0.5, 0.9, 1.0):
        assert single.delay_quantile_s(q) == whole.delay_quantile_s(q)
    assert whole.delay_quantile_s(1.0) == pytest.approx(2.001)  # 2.0 is in bin [2.0, 2.001)
    assert whole.delay_quantile_s(0.0) == pytest.approx(1.011)  # 1.01 in [1.010, 1.011)
    assert whole.counts(0)["delivered"] == single.counts(0)["delivered"] == 100
