"""Relay: AODV's shortest route whose intermediate nodes loiter at their cell's centre."""

from __future__ import annotations

import pytest

from tests.uav_agent.routing_net import RoutingNet
from tests.uav_agent.test_routing_aodv import DIAMOND, T0


def relay_diamond() -> RoutingNet:
    net = RoutingNet("relay", DIAMOND)
    net.run_until(T0)
    net.start_flow(1)
    net.run_until(10.0)
    return net


def test_relays_loiter_at_their_cell_centre() -> None:
    net = relay_diamond()
    assert net.route(1) == (1, 2, 0)
    # A at (2450, 900) is in cell (24, 9), centre (2450, 950).
    assert net.routing[2].relay_point(net.now) == (2450.0, 950.0)
    for n in (0, 1, 3, 4, 5):  # not the source, not the BS, not off the route
        assert net.routing[n].relay_point(net.now) is None
    (on,) = net.records_of("relay_on")
    assert on.node_id == 2 and on.details == {"flow": 1, "point": [2450.0, 950.0]}
    assert on.time_s == pytest.approx(T0 + 0.003)  # when the RREP passed A


def test_failed_relay_link_gives_a_new_shortest_route_and_new_relays() -> None:
    net = relay_diamond()
    # A's link to the BS breaks (A drifts north, still next to S): RERR, A stops relaying at
    # once, S rediscovers through B, which becomes the relay at (3550, 950).
    net.move(2, 10.2, position=(2450.0, 2200.0))
    net.run_until(11.0)
    assert net.route(1) == (1, 3, 0)
    assert net.routing[2].relay_point(net.now) is None
    assert net.routing[3].relay_point(net.now) == (3550.0, 950.0)
    got = [(r.kind, r.node_id, r.details["point"]) for r in net.records if "relay" in r.kind]
    assert got == [
        ("relay_on", 2, [2450.0, 950.0]),
        ("relay_off", 2, [2450.0, 950.0]),
        ("relay_on", 3, [3550.0, 950.0]),
    ]
    assert [r.details["reason"] for r in net.records_of("route_break")] == ["rerr"]


def test_replaced_route_relay_lapses_without_traffic() -> None:
    net = relay_diamond()
    # A moves out of S's range but stays next to the BS: S's link break, a new route via B;
    # A keeps its (now unused) entry until route_timeout_s after the last data (10.0 s).
    net.move(2, 10.2, position=(2450.0, 300.0))
    net.run_until(19.99)
    assert net.route(1) == (1, 3, 0)
    assert net.routing[2].relay_point(net.now) == (2450.0, 950.0)
    net.run_until(20.0)
    assert net.routing[2].relay_point(net.now) is None
    offs = net.records_of("relay_off", node=2)
    assert len(offs) == 1 and offs[0].time_s == 20.0
