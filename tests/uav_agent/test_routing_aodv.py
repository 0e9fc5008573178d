"""AODV over the test network: flooding, first RREP, next hops, RERR, retries, timers.

Geometry (metres; R = 1000 m), the "diamond" used throughout the routing tests::

    C(4) 3000,2300
    S(1) 3000,1600        D(5) 2300,1500
    A(2) 2450,900   B(3) 3550,900
    BS(0) 3000,200

S-A = S-B = A-BS = B-BS = sqrt(550^2 + 700^2) = 890.2; S-C = 700; S-D = 707.1; A-D = 618.5;
S-BS = 1400, A-B = 1100, C and D are out of range of the BS and of B.
"""

from __future__ import annotations

import math

import pytest

from tests.uav_agent.routing_net import RoutingNet
from uav_agent.mesh.routing_packets import Rerr, Rrep, Rreq
from uav_agent.routing.base import FlowState, RoutingParams
from uav_agent.routing.flow import FlowEvent

DIAMOND = {
    1: (3000.0, 1600.0),
    2: (2450.0, 900.0),
    3: (3550.0, 900.0),
    4: (3000.0, 2300.0),
    5: (2300.0, 1500.0),
}
T0 = 4.5  # two Hello rounds (0, 2, 4 s) have run: every table is full


def diamond(scheme: str = "aodv", **kw: object) -> RoutingNet:
    net = RoutingNet(scheme, DIAMOND, **kw)  # type: ignore[arg-type]
    net.run_until(T0)
    return net


def test_aodv_floods_and_the_bs_answers_only_the_first_copy() -> None:
    net = diamond()
    net.start_flow(1)
    net.run_until(T0 + 0.1)
    # Every UAV floods its first copy once: S, A, B, C and D (C and D are farther from the
    # BS than S, which AODV does not care about); nobody twice.
    senders = sorted(d.sender for d in net.sent_of(Rreq))
    assert senders == [1, 2, 3, 4, 5]
    # The BS heard A's and B's copies 2 ms after the RREQ left S; it answers A's (first).
    copies_at_bs = net.delivered_of(Rreq, receiver=0)
    assert [d.sender for d in copies_at_bs] == [2, 3]
    rreps = net.sent_of(Rrep, sender=0)
    assert len(rreps) == 1 and rreps[0].dest == 2
    assert isinstance(rreps[0].packet, Rrep) and rreps[0].packet.route == (1, 2, 0)
    assert net.r(0).counters["rreq_duplicate"] == 1
    # The source took it: route up, and A installed the forward entry toward the BS.
    assert net.route(1) == (1, 2, 0)
    assert net.next_hops(1, [1, 2, 3]) == {1: 2, 2: 0, 3: None}
    ups = net.records_of("route_up", node=1)
    assert [u.details for u in ups] == [
        {"flow": 1, "route": [1, 2, 0], "hops": 2, "how": "discovery"}
    ]
    assert net.records_of("discovery", 1)[0].details == {"flow": 1, "rreq_id": 1, "attempt": 0}
    # RREQ S->A, A->BS, RREP BS->A, A->S: four hops of 1 ms.
    assert math.isclose(ups[0].time_s, T0 + 0.004)
    assert not net.records_of("rrep_choice")


def test_aodv_rerr_on_a_broken_next_hop_and_rediscovery() -> None:
    net = diamond()
    net.start_flow(1)
    net.run_until(10.0)
    assert net.route(1) == (1, 2, 0)
    assert net.data_delivered[1] > 0
    # A drifts north out of the BS's range but stays next to S: at (2450, 2200) A-S = 814 m,
    # A-BS = 2074 m. The next data packet A forwards to the BS goes unacknowledged.
    net.move(2, 10.2, position=(2450.0, 2200.0))
    net.run_until(11.0)
    assert (10.5, 2, 0) in net.link_breaks
    rerrs = net.sent_of(Rerr, sender=2)
    assert len(rerrs) == 1 and rerrs[0].dest == 1
    assert isinstance(rerrs[0].packet, Rerr) and rerrs[0].packet.reporter_id == 2
    assert net.routing[2].next_hop(net.now, 1) is None  # A dropped its entry
    breaks = net.records_of("route_break", node=1)
    assert [b.details for b in breaks] == [{"flow": 1, "route": [1, 2, 0], "reason": "rerr"}]
    # ... and S rediscovered at once (attempt 0, a new RREQ id); only B reaches the BS now.
    discoveries = [d.details for d in net.records_of("discovery", 1)]
    assert discoveries == [
        {"flow": 1, "rreq_id": 1, "attempt": 0},
        {"flow": 1, "rreq_id": 2, "attempt": 0},
    ]
    assert net.records_of("discovery", 1)[1].time_s == breaks[0].time_s
    assert net.route(1) == (1, 3, 0)
    assert net.next_hops(1, [1, 3]) == {1: 3, 3: 0}


def test_aodv_link_break_at_the_source() -> None:
    net = diamond()
    net.start_flow(1)
    net.run_until(10.0)
    net.kill(2, 10.2)
    net.run_until(11.0)
    breaks = net.records_of("route_break", node=1)
    assert [b.details["reason"] for b in breaks] == ["link"]
    assert net.route(1) == (1, 3, 0)


def test_aodv_entries_expire_without_traffic() -> None:
    params = RoutingParams(scheme="aodv", route_timeout_s=10.0)
    net = diamond(params=params, data_period_s=None)  # no data: nothing refreshes A
    net.start_flow(1)
    net.run_until(T0 + 0.1)
    entry = net.r(2).table.get(1, net.now)
    # A installed its entry when the RREP passed it, 3 ms after the RREQ left S.
    assert entry is not None and math.isclose(entry.expires_at_s, T0 + 0.003 + 10.0)
    assert net.routing[2].get_timer() == entry.expires_at_s
    net.run_until(entry.expires_at_s - 1e-6)
    assert net.routing[2].next_hop(net.now, 1) == 0
    net.run_until(entry.expires_at_s)
    assert net.routing[2].next_hop(net.now, 1) is None
    assert net.route(1) == (1, 2, 0)  # the source's route does not time out


def test_discovery_retries_on_rfc_3561_schedule_then_starts_again_at_once() -> None:
    # A lone source: nobody answers. RFC 3561 6.3: the wait after attempt k is
    # NET_TRAVERSAL_TIME x 2^k, NET_TRAVERSAL_TIME = 2 x 40 ms x 15 hops = 1.2 s; 2 retries:
    # RREQs at 10, 11.2, 13.6; given up at 18.4, and a new discovery at once (no hold-off:
    # a continuous flow always has data), on the same schedule again.
    params = RoutingParams(scheme="aodv")
    assert params.net_traversal_time_s == pytest.approx(1.2)
    assert [params.rrep_wait_s(k) for k in range(3)] == pytest.approx([1.2, 2.4, 4.8])
    net = RoutingNet("aodv", {1: (500.0, 5000.0)}, params=params)
    net.run_until(10.0)
    src = net.routing[1]
    src.start_flow(10.0, 1)
    assert src.flow_state(1) == FlowState.DISCOVERING
    assert src.get_timer() == pytest.approx(11.2)
    src.handle_timer(10.5)  # early: nothing happens
    assert src.get_timer() == pytest.approx(11.2)
    net.run_until(11.2)
    assert src.get_timer() == pytest.approx(13.6)
    net.run_until(13.6)
    assert src.get_timer() == pytest.approx(18.4)
    net.run_until(18.4)
    assert src.flow_state(1) == FlowState.DISCOVERING
    assert src.get_timer() == pytest.approx(19.6)
    net.run_until(30.0)
    got = [(r.time_s, r.kind, r.details.get("attempt")) for r in net.records if r.node_id == 1]
    expected = [
        (10.0, "discovery", 0),
        (11.2, "discovery", 1),
        (13.6, "discovery", 2),
        (18.4, "discovery_failed", None),
        (18.4, "discovery", 0),
        (19.6, "discovery", 1),
        (22.0, "discovery", 2),
        (26.8, "discovery_failed", None),
        (26.8, "discovery", 0),
        (28.0, "discovery", 1),
    ]
    assert [(k, a) for _, k, a in got] == [(k, a) for _, k, a in expected]
    assert [t for t, _, _ in got] == pytest.approx([t for t, _, _ in expected])
    rreqs = [d.packet for d in net.sent_of(Rreq, 1)]
    assert [p.rreq_id for p in rreqs if isinstance(p, Rreq)] == list(range(1, 9))


def test_discovery_holdoff_delays_the_next_discovery() -> None:
    # With a hold-off (not RFC 3561's default), the source waits in IDLE before starting again.
    params = RoutingParams(scheme="aodv", discovery_holdoff_s=5.0)
    net = RoutingNet("aodv", {1: (500.0, 5000.0)}, params=params)
    src = net.routing[1]
    src.start_flow(0.0, 1)
    net.run_until(8.5)
    assert src.flow_state(1) == FlowState.IDLE
    assert src.get_timer() == pytest.approx(8.4 + 5.0)
    net.run_until(13.5)
    assert src.flow_state(1) == FlowState.DISCOVERING
    assert len(net.records_of("discovery", node=1)) == 4


def test_late_timer_call_catches_up() -> None:
    net = RoutingNet("aodv", {1: (500.0, 5000.0)})
    src = net.routing[1]
    src.start_flow(10.0, 1)
    src.handle_timer(12.5)  # late: the first timeout (11.2) fires now, the retry waits 2.4 s
    assert src.get_timer() == pytest.approx(14.9)
    assert [r.details["attempt"] for r in src.records() if r.kind == "discovery"] == [0, 1]


def test_unknown_state_event_pairs_are_ignored_and_counted() -> None:
    net = RoutingNet("aodv", {1: (500.0, 5000.0)})
    src = net.r(1)
    src.start_flow(0.0, 1)
    src.start_flow(0.1, 1)  # START while DISCOVERING: not in the table
    src.on_link_break(0.2, 7)  # LINK_BREAK while DISCOVERING
    src.on_packet(0.3, 7, Rerr(7, ()))  # nothing for flow 1: no event at all
    assert src.flow_state(1) == FlowState.DISCOVERING
    assert src.ignored_events == {
        (FlowState.DISCOVERING, FlowEvent.START): 1,
        (FlowState.DISCOVERING, FlowEvent.LINK_BREAK): 1,
    }
    assert src.get_timer() == pytest.approx(1.2)  # the discovery timer was not disturbed
