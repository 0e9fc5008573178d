"""Relay: AODV's shortest route over links that survive loitering; relays circle their own
point and keep the role until a relay fails."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from fw_sim.model.fleet import Fleet
from fw_sim.model.params import AirframeParams
from gcs.engine import SwarmEngine
from tests.uav_agent.routing_net import RoutingNet
from uav_agent.config import Scenario, load_scenario
from uav_agent.mesh.routing_packets import Rreq
from uav_agent.routing.relay import (
    RelayParams,
    RelayRouting,
    link_survives_loiter,
    loiter_reach_m,
    min_turn_radius_m,
    steady_radius_m,
    tangent_circle,
    tangent_reach_m,
)
from uav_agent.routing.rerr import FlowError, make_rerrs

T0 = 4.5  # Hello rounds at 0, 2 and 4 s have run: every table is full

# Static nodes (speed 0: steady radius = half a cell, 50 m; reach 50 m; link limit R - 50 m,
# so a hop may be 850 m between two would-be relays, 900 m to the BS).
# S at 1800 m north of the BS. Plain AODV takes S-A-BS (880 m and 920 m); Relay must not:
# S-A fails (880 + 50 + 50 > 950), and so does A-BS (920 + 50 + 0).
CHAIN = {
    1: (3000.0, 2000.0),  # S, the source
    2: (3000.0, 1120.0),  # A: 880 m from S, 920 m from the BS: too far for loitering
    3: (2900.0, 1400.0),  # B: 608 m from S
    4: (2900.0, 750.0),  # C: 650 m from B, 559 m from the BS
}
FAR = (500.0, 5500.0)


def relay_at(net: RoutingNet, nid: int) -> RelayRouting:
    r = net.routing[nid]
    assert isinstance(r, RelayRouting)
    return r


def circles_sent(net: RoutingNet, sender: int, receiver: int) -> list[object]:
    """The relay circles of the RREQ copies ``sender`` delivered to ``receiver``."""
    return [
        d.packet.sender_circle
        for d in net.delivered
        if d.sender == sender and d.receiver == receiver and isinstance(d.packet, Rreq)
    ]


def chain(**positions: tuple[float, float]) -> RoutingNet:
    layout = dict(CHAIN)
    for key, pos in positions.items():
        layout[int(key.removeprefix("n"))] = pos
    net = RoutingNet("relay", layout)
    net.run_until(T0)
    net.start_flow(1)
    net.run_until(10.0)
    return net


# --- geometry -----------------------------------------------------------------------------


def test_steady_radius_and_reach_follow_the_turn_model() -> None:
    p = RelayParams()
    # 20 m/s, 60 deg: r_min = 400 / (9.80665 tan 60) = 23.549 m; 1.1 r_min < half a cell.
    assert min_turn_radius_m(20.0, 60.0) == pytest.approx(23.549, abs=1e-3)
    assert steady_radius_m(20.0, p, 100.0) == 50.0
    # 40 m/s: r_min = 94.197 m, 1.1 r_min = 103.617 m.
    assert steady_radius_m(40.0, p, 100.0) == pytest.approx(103.617, abs=0.001)
    # Reach: max(r, 2 r_min) + 1.6 s of flight.
    assert loiter_reach_m(50.0, 20.0, p) == pytest.approx(50.0 + 32.0)
    assert loiter_reach_m(103.617, 40.0, p) == pytest.approx(2 * 94.197 + 64.0, abs=0.001)
    assert loiter_reach_m(50.0, 0.0, p) == 50.0


def test_link_survives_loiter_is_centre_distance_plus_both_reaches() -> None:
    a, b = (0.0, 0.0), (600.0, 800.0)  # 1000 m apart
    assert link_survives_loiter(a, 0.0, b, 0.0, 1000.0)
    assert link_survives_loiter(a, 40.0, b, 60.0, 1100.0)
    assert not link_survives_loiter(a, 40.0, b, 60.1, 1100.0)


@pytest.mark.parametrize("speed", [20.0, 40.0])
def test_fw_sim_planes_told_to_circle_their_own_position_stay_within_the_reach(
    speed: float,
) -> None:
    # The plane is at the circle's centre when told to loiter (what a new relay does); it
    # must stay within loiter_reach_m of the point and then hold the steady radius.
    p = RelayParams()
    r = steady_radius_m(speed, p, 100.0)
    reach = loiter_reach_m(r, speed, p)
    worst = 0.0
    for heading in np.linspace(0.0, 2 * math.pi, 6, endpoint=False):
        fleet = Fleet(1, AirframeParams(cruise_speed=speed, max_speed=50.0), dt=0.2)
        fleet.flying[:] = True
        fleet.speed[:] = speed
        fleet.heading[:] = heading
        fleet.set_loiter(0, (0.0, 0.0), r, True)
        for k in range(1000):  # 200 s
            fleet.step()
            d = math.hypot(fleet.east[0], fleet.north[0])
            worst = max(worst, d)
            if k >= 500:  # after 100 s: on the circle
                assert d == pytest.approx(r, abs=0.5)
    assert worst <= reach
    assert worst > reach - 70.0  # the bound is not idly loose


def test_the_tangent_circle_runs_through_the_position_on_the_side_nearer_the_previous_hop() -> None:
    p, v = (1000.0, 2000.0), (30.0, 40.0)  # heading 37 deg east of north, 50 m/s
    for toward, clockwise in (((2000.0, 1000.0), True), ((0.0, 3000.0), False)):
        centre, cw = tangent_circle(p, v, 80.0, toward)
        assert cw is clockwise
        radial = (p[0] - centre[0], p[1] - centre[1])
        assert math.hypot(*radial) == pytest.approx(80.0, abs=0.01)  # through the position
        assert radial[0] * v[0] + radial[1] * v[1] == pytest.approx(0.0, abs=1.0)  # tangent
        # Flying along v on a clockwise circle, the centre is on the right: cross(v, c - p) < 0.
        cross = v[0] * (centre[1] - p[1]) - v[1] * (centre[0] - p[0])
        assert (cross < 0.0) is clockwise
    assert tangent_reach_m(103.6, 40.0, RelayParams()) == pytest.approx(103.6 + 44.0)


@pytest.mark.parametrize("bank", [45.0, 60.0])
@pytest.mark.parametrize("speed", [15.0, 20.0, 30.0, 40.0])
def test_fw_sim_planes_told_to_circle_through_their_position_stay_within_the_tangent_reach(
    speed: float, bank: float
) -> None:
    # A new relay: on the circle, heading along it, at any bank (even the limit the other
    # way), when told to loiter; it must stay within tangent_reach_m of the centre.
    p = RelayParams(max_bank_deg=bank)
    r = steady_radius_m(speed, p, 100.0)
    reach = tangent_reach_m(r, speed, p)
    old_reach = loiter_reach_m(r, speed, p)
    worst = 0.0
    for heading in np.linspace(0.0, 2 * math.pi, 6, endpoint=False):
        for bank0 in (-bank, 0.0, bank):
            for toward in ((-5000.0, 0.0), (5000.0, 0.0)):
                af = AirframeParams(cruise_speed=speed, max_speed=50.0, max_bank_deg=bank)
                fleet = Fleet(1, af, dt=0.2)
                fleet.flying[:] = True
                fleet.speed[:] = speed
                fleet.heading[:] = heading
                fleet.bank[:] = math.radians(bank0)
                velocity = (speed * math.sin(heading), speed * math.cos(heading))
                centre, cw = tangent_circle((0.0, 0.0), velocity, r, toward)
                fleet.set_loiter(0, centre, r, cw)
                for k in range(600):  # 120 s
                    fleet.step()
                    d = math.hypot(fleet.east[0] - centre[0], fleet.north[0] - centre[1])
                    worst = max(worst, d)
                    if k >= 400:  # after 80 s: on the circle
                        assert d == pytest.approx(r, abs=0.5)
    assert worst <= reach
    assert worst > r + 0.3 * (reach - r)  # the bound is not idly loose
    assert reach < old_reach  # what joining on the tangent saves


# --- route choice and the relays' circle -------------------------------------------------------


def test_the_route_avoids_a_link_too_long_to_survive_loitering() -> None:
    net = chain()
    assert net.route(1) == (1, 3, 4, 0)
    assert relay_at(net, 2).counters["rreq_loiter_link"] >= 1  # A refused S's copy
    assert relay_at(net, 2).relay_circle(net.now) is None


def test_at_40_mps_relays_joining_on_their_tangent_keep_links_a_centred_circle_cannot() -> None:
    # A and B fly east at 40 m/s (steady radius 103.6 m, tangent reach 147.6 m; a circle
    # centred on itself would reach 252.4 m) and are at x = 3000 when S's RREQ arrives.
    # S (static, source: 100 m) is 700 m north of A, A 550 m north of B, B 400 m north of
    # the BS. Centred circles: 700 + 100 + 252 and 550 + 2 x 252 exceed 950 m: no route.
    # On the tangent, each circle on the side of its previous hop: 596 + 100 + 148,
    # 550 + 2 x 148 and 504 + 148 + 0 are all within 950 m.
    t_rreq = T0 + 0.001
    layout = {
        1: (3000.0, 1850.0),
        2: (3000.0 - 40 * t_rreq, 1150.0),
        3: (3000.0 - 40 * t_rreq, 600.0),
    }
    net = RoutingNet("relay", layout, velocities={2: (40.0, 0.0), 3: (40.0, 0.0)})
    net.run_until(T0)
    net.start_flow(1)
    net.run_until(T0 + 1.0)
    assert net.route(1) == (1, 2, 3, 0)
    for nid in (2, 3):
        assert relay_at(net, nid).counters["rreq_loiter_link"] == 0
    assert relay_at(net, 0).counters["rreq_loiter_link"] == 1  # A's own copy: 950 m away
    radius = steady_radius_m(40.0, RelayParams(), 100.0)
    for nid, y in ((2, 1150.0), (3, 600.0)):
        circle = relay_at(net, nid).relay_circle(net.now)
        assert circle is not None
        assert circle[0] == pytest.approx((3000.0, y + radius), abs=0.05)  # north: S's side
        assert circle[1] == pytest.approx(radius, abs=0.05)
        assert relay_at(net, nid).relay_clockwise(net.now) is False  # east, turning north
    # B tested the A-B link against the circle A sent in the RREQ it forwarded.
    sent = circles_sent(net, 2, 3)
    a_circle = relay_at(net, 2).relay_circle(net.now)
    assert sent and a_circle is not None
    assert sent[0] == (a_circle[0], pytest.approx(radius, abs=0.05))


def test_a_new_source_counts_as_circling_at_the_target_radius() -> None:
    # S has just found its target and will circle at 100 m (its Hello does not say so yet);
    # X is 820 m from S: 820 + 50 + 50 would pass, 820 + 100 + 50 > 950 does not.
    net = RoutingNet("relay", {1: (3000.0, 2000.0), 2: (3000.0, 1180.0)})
    net.run_until(T0)
    net.start_flow(1)
    net.run_until(5.0)
    assert relay_at(net, 2).counters["rreq_loiter_link"] == 1
    assert relay_at(net, 2).counters["rreq_duplicate"] == 0


def test_aodv_takes_the_long_link_that_relay_refuses() -> None:
    net = RoutingNet("aodv", CHAIN)
    net.run_until(T0)
    net.start_flow(1)
    net.run_until(10.0)
    assert net.route(1) == (1, 2, 0)


def test_relays_circle_where_they_forwarded_the_rreq_at_the_steady_radius() -> None:
    layout = dict(CHAIN)
    net = RoutingNet("relay", layout, velocities={3: (20.0, 0.0)})  # B flies east
    net.run_until(T0)
    net.start_flow(1)
    net.run_until(10.0)
    assert net.route(1) == (1, 3, 4, 0)
    rreq_time = T0 + 0.001  # S's RREQ reaches B one hop delay after the start
    b_then = net.nodes[3].position_at(rreq_time)
    circle = relay_at(net, 3).relay_circle(net.now)
    assert circle is not None
    # 20 m/s: around where B forwarded the RREQ (the centred circle keeps its links, and a
    # tangent one, 50 m off, could only lengthen the next).
    assert circle[0] == pytest.approx(b_then)
    assert circle[1] == 50.0  # 20 m/s: the half-cell floor
    (on_b,) = net.records_of("relay_on", node=3)
    assert on_b.time_s > rreq_time  # taken when the RREP passed, not where B was then
    assert on_b.details["point"] == pytest.approx(list(b_then))
    assert on_b.details["clockwise"] is True
    c = relay_at(net, 4).relay_circle(net.now)
    assert c == (CHAIN[4], 50.0)
    for n in (0, 1, 2):  # the BS, the source, the node off the route
        assert net.routing[n].relay_point(net.now) is None
    assert not [
        d for d in net.delivered if isinstance(d.packet, Rreq) and d.packet.sender_circle
    ]  # no tangent circle to send


def test_at_20_mps_a_tangent_circle_keeps_a_link_the_centred_one_cannot() -> None:
    # B flies east at 20 m/s, 800 m south of S (static source: 100 m) when S's RREQ comes:
    # centred, 800 + 100 + 82 > 950; on the tangent, on S's side, 750 + 100 + 72 <= 950. C
    # (static) is 650 m from that centre, 400 m from the BS.
    t_rreq = T0 + 0.001
    layout = {1: (3000.0, 2000.0), 2: (3000.0 - 20 * t_rreq, 1200.0), 3: (3000.0, 600.0)}
    net = RoutingNet("relay", layout, velocities={2: (20.0, 0.0)})
    net.run_until(T0)
    net.start_flow(1)
    net.run_until(T0 + 1.0)
    assert net.route(1) == (1, 2, 3, 0)
    circle = relay_at(net, 2).relay_circle(net.now)
    assert circle is not None
    assert circle[0] == pytest.approx((3000.0, 1250.0))
    assert circle[1] == 50.0
    assert relay_at(net, 2).relay_clockwise(net.now) is False
    # B's copy carried the circle C tested the link against.
    assert circles_sent(net, 2, 3) == [circle]
    assert relay_at(net, 3).relay_circle(net.now) == ((3000.0, 600.0), 50.0)  # static


# --- keeping and leaving the role -------------------------------------------------------------


def test_a_relay_keeps_its_role_through_a_rerr() -> None:
    net = chain()
    b = relay_at(net, 3)
    entry = b.table.get(1, net.now)
    assert entry is not None
    circle = b.relay_circle(net.now)
    # C reports the route broken (as after a lost unicast): B drops its entry, passes the
    # RERR on, S rediscovers; B and C keep circling, and the new route is the same chain.
    (rerr,) = make_rerrs(4, [FlowError(1, entry.route_id, energy=False)])
    net.at(10.1, lambda: net.routing[3].on_packet(net.now, 4, rerr))
    net.run_until(10.2)
    assert [r.details["reason"] for r in net.records_of("route_break")] == ["rerr"]
    assert net.route(1) == (1, 3, 4, 0)
    net.run_until(60.0)
    assert b.relay_circle(net.now) == circle
    assert relay_at(net, 4).relay_circle(net.now) == (CHAIN[4], 50.0)
    assert net.records_of("relay_off") == []
    assert len(net.records_of("route_break")) == 1


def test_a_relay_leaves_its_role_when_the_next_relay_dies_and_a_new_route_forms() -> None:
    # C dies at 12.2 s. B's next unicast to C fails: B drops its entry and sends a RERR,
    # but keeps circling until C's Hellos are missed (C's last Hello at 12 s + 4.2 s); no
    # other route exists until D and E (mirror images of B and C) arrive at 20 s, and then
    # source's next discovery sets up a new route over E (and B or D): new relays.
    d, e = (3100.0, 1400.0), (3100.0, 750.0)
    net = RoutingNet("relay", {**CHAIN, 5: FAR, 6: FAR})
    net.run_until(T0)
    net.start_flow(1)
    net.run_until(10.0)
    assert net.route(1) == (1, 3, 4, 0)
    net.kill(4, 12.2)
    net.run_until(16.0)
    assert [r.details["reason"] for r in net.records_of("route_break")] == ["rerr"]
    assert relay_at(net, 3).relay_point(net.now) is not None  # the RERR did not release it
    assert relay_at(net, 3).table.get(1, net.now) is None
    net.run_until(18.0)
    assert relay_at(net, 3).relay_point(net.now) is None
    (off,) = net.records_of("relay_off", node=3)
    assert off.details["reason"] == "relay_lost"
    assert 16.2 <= off.time_s <= 17.3
    net.move(5, 20.0, position=d)
    net.move(6, 20.0, position=e)
    net.run_until(60.0)
    route = net.route(1)
    assert route is not None and len(route) == 4 and 4 not in route
    assert route[2] == 6  # E: the only way to the BS now (B, alive, may be back on it)
    for n in route[1:-1]:
        circle = relay_at(net, n).relay_circle(net.now)
        assert circle == (net.position(n), 50.0)


# S 1400 m from the BS: the chain S-B-C-BS first; D, arriving later, offers S-D-BS.
SHORT = {
    1: (3000.0, 1600.0),
    3: (2800.0, 1200.0),
    4: (2800.0, 600.0),
    5: FAR,
}
D_SHORT = (3250.0, 900.0)  # 743 m from S and from the BS


def short_net() -> RoutingNet:
    net = RoutingNet("relay", SHORT)
    net.run_until(T0)
    net.start_flow(1)
    net.run_until(5.0)
    assert net.route(1) == (1, 3, 4, 0)
    net.move(5, 6.0, position=D_SHORT)
    net.run_until(10.0)
    return net


def test_relays_a_new_route_leaves_out_lapse_after_hold_s() -> None:
    # A RERR at 10.1 s makes S rediscover, and the shortest route is now S-D-BS. B and C,
    # alive and still heard, keep circling until hold_s (30 s) without the flow's data,
    # then go back to searching.
    net = short_net()
    entry = relay_at(net, 3).table.get(1, net.now)
    assert entry is not None
    (rerr,) = make_rerrs(4, [FlowError(1, entry.route_id, energy=False)])
    net.at(10.1, lambda: net.routing[3].on_packet(net.now, 4, rerr))
    net.run_until(11.0)
    assert net.route(1) == (1, 5, 0)
    net.run_until(10.0 + 29.0)
    assert relay_at(net, 3).relay_point(net.now) is not None
    assert relay_at(net, 4).relay_point(net.now) is not None
    net.run_until(10.0 + 31.5)
    for n in (3, 4):
        assert relay_at(net, n).relay_point(net.now) is None
        (off,) = net.records_of("relay_off", node=n)
        assert off.details["reason"] == "idle"
    assert relay_at(net, 5).relay_point(net.now) == D_SHORT


def test_a_relay_low_on_energy_leaves_and_the_source_routes_around_it() -> None:
    net = short_net()
    net.set_energy(3, 10.0, 15.0)  # below En_th = 20 %
    net.run_until(13.0)
    (off,) = net.records_of("relay_off", node=3)
    assert off.details["reason"] == "energy" and 10.0 <= off.time_s <= 11.01
    assert [r.details["reason"] for r in net.records_of("route_break")] == ["energy"]
    assert net.route(1) == (1, 5, 0)
    assert relay_at(net, 3).table.get(1, net.now) is None


# --- the whole stack (engine: agent cores, fw_sim planes, the TDMA channel) ----------------


def relay_scenario(file: str, duration_s: float, *overrides: str) -> Scenario:
    """A scenario file run with Relay at 1 Mbit/s, measured over the whole run."""
    return load_scenario(
        Path(__file__).resolve().parents[2] / "scenarios" / file,
        [
            f"run.duration_s={duration_s}",
            "run.metrics_start_s=0",
            f"run.metrics_end_s={duration_s}",
            "routing.scheme=relay",
            "radio.data_rate_mbps=1.0",
            *overrides,
        ],
    )


def test_a_relay_route_without_failures_never_breaks_over_1000_s() -> None:
    # 10 UAVs fly BS-CAP; the one that finds the target (1.4 km north of the BS, found at
    # 434 s with seed 4) sets up a route whose two relays circle their points for the rest
    # of the run: one route, no break, no relay released.
    s = relay_scenario(
        "defaults.yaml",
        1000.0,
        "swarm.uavs=10",
        "targets.set=null",
        "targets.positions_m=[[3000, 1600]]",
        # The published BS-connectivity rule: the route, not the search, is under test, and
        # the distributed rule's tuning must not move the layout.
        "mobility.connectivity=oracle",
    )
    result = SwarmEngine(s, 4).run()
    kinds = [r.kind for r in result.records]
    assert kinds.count("target_found") == 1
    assert kinds.count("route_up") == 1
    assert "route_break" not in kinds
    assert "relay_off" not in kinds
    assert kinds.count("relay_on") >= 1
    m = result.metrics.scalars
    assert m["route_breaks"] == 0
    assert m["pdr"] > 95.0


def test_the_bs_and_the_uavs_take_the_scenario_s_relay_parameters() -> None:
    from uav_agent.core.agent import UavAgent
    from uav_agent.core.base_station import BaseStation
    from uav_agent.core.params import agent_params_from_scenario

    s = load_scenario(
        Path(__file__).resolve().parents[2] / "scenarios" / "defaults.yaml",
        ["routing.scheme=relay", "routing.relay_link_margin_m=77"],
    )
    params = agent_params_from_scenario(s)
    bs = BaseStation(params, np.random.default_rng(0))
    uav = UavAgent(1, params, np.random.default_rng(1))
    for node in (bs, uav):
        assert isinstance(node.routing, RelayRouting)
        assert node.routing.relay.link_margin_m == 77.0


def test_at_40_mps_a_relay_route_comes_up_and_its_links_stay_in_range() -> None:
    # The paper's fast setting: 30 UAVs at 40 m/s, target C3. Relays circling their own
    # position (links of at most 446 m) never got a route here; joining on the tangent, the
    # route comes up, never breaks, and every link of it stays within R - margin while the
    # relays circle (measured from the planes' true positions, sampled every second).
    s = relay_scenario("c3.yaml", 600.0, "swarm.uavs=30", "swarm.speed_mps=40")
    samples: list[tuple[float, np.ndarray]] = []
    engine = SwarmEngine(s, 1, observer=lambda e, t: samples.append((t, e.positions.copy())))
    result = engine.run()
    ups = [r for r in result.records if r.kind == "route_up"]
    assert len(ups) == 1
    assert not [r for r in result.records if r.kind in ("route_break", "relay_off")]
    route = ups[0].details["route"]
    assert len(route) >= 3  # through relays
    links = [
        float(np.hypot(*(pos[a] - pos[b])))
        for t, pos in samples
        if t >= ups[0].time_s
        for a, b in itertools.pairwise(route)
    ]
    assert len(links) > 10 * (len(route) - 1)  # sampled for more than 10 s
    limit = s.world.radio_range_m - s.routing.relay_link_margin_m
    assert max(links) <= limit
    # The copies the loiter test refused are in the run's routing counters.
    assert result.routing_counters["rreq_loiter_link"] > 0
