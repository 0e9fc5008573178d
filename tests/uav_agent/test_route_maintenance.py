"""Route maintenance (``algorithms.md``, "Route maintenance", revised 2026-12-18): make
before break, RFC 3561 retry timing without a hold-off, the looser direction rule for
RREQs toward the BS, and link lifetimes of loitering nodes predicted along their circles.

Geometry: R = 1000 m, BS at (3000, 200) (see :mod:`tests.uav_agent.routing_net`).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from tests.uav_agent.routing_net import RoutingNet
from uav_agent.config import load_scenario
from uav_agent.config.errors import ScenarioError
from uav_agent.core.agent import UavAgent
from uav_agent.core.io import Telemetry
from uav_agent.core.params import AgentParams, agent_params_from_scenario
from uav_agent.mesh.hello import Hello
from uav_agent.mesh.neighbours import NeighbourRecord
from uav_agent.routing.base import FlowState, OwnState, RoutingParams
from uav_agent.routing.metrics import link_lifetime, llt_with_loiter
from uav_agent.routing.neighbourhood import llt_to

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
T0 = 4.5  # Hello rounds at 0, 2, 4 s have run: every table is full

# --- make before break -------------------------------------------------------------------


def test_route_below_ttl_keeps_delivering_while_the_new_discovery_runs() -> None:
    # Chain S(1) (3000, 1800) - A(2) (3000, 900) - BS. S flies north at 10 m/s from 11.5 s:
    # it leaves A at 21.5 s. The Notify_Source of 19.008 predicts LLT(S, A) = 2.49 s <= TTL
    # and the pipe holds nothing else: a new discovery starts with the route still in use.
    # N(3) arrives at (3300, 1000) at 18.5 s, in range of S and of the BS, but nobody has
    # heard its Hello before 20 s: the first RREQ (19.008) finds nothing (A refuses the
    # short link, N does not know S yet), the retry of 20.208 (RFC 3561: 1.2 s after the
    # first) goes through N. When the RREP window closes (20.71) the flow switches to
    # S-N-BS: no break, and data flowed on S-A-BS all along.
    net = RoutingNet("pipe", {1: (3000.0, 1800.0), 2: (3000.0, 900.0), 3: (5500.0, 5500.0)})
    net.run_until(T0)
    net.start_flow(1)
    net.move(1, 11.5, velocity=(0.0, 10.0))
    net.move(3, 18.5, position=(3300.0, 1000.0))
    net.run_until(19.01)
    (redisc,) = net.records_of("rediscovery")
    assert redisc.details == {"flow": 1, "route": [1, 2, 0], "reason": "lifetime"}
    assert redisc.time_s == pytest.approx(19.008)
    assert net.routing[1].flow_state(1) == FlowState.REDISCOVERING
    before = net.data_delivered[1]
    net.run_until(20.6)
    # Data sent at 19.5, 20.0 and 20.5 still crossed the old route.
    assert net.data_delivered[1] == before + 3
    assert net.route(1) == (1, 2, 0)
    assert net.routing[1].flow_state(1) == FlowState.RECOLLECTING
    assert net.r(3).counters["rreq_unknown_sender"] == 1
    net.run_until(25.0)
    (switch,) = net.records_of("route_switch")
    assert switch.details == {
        "flow": 1,
        "old": [1, 2, 0],
        "new": [1, 3, 0],
        "reason": "rediscovery",
    }
    assert switch.time_s == pytest.approx(20.208 + 0.001 * 2 + 0.5, abs=0.01)
    assert not net.records_of("route_break")
    assert not net.link_breaks
    assert net.route(1) == (1, 3, 0)
    assert net.next_hops(1, [1, 3]) == {1: 3, 3: 0}
    # Every data round from the start of the route to the end delivered (2 a second).
    assert net.data_delivered[1] == before + 3 + 9
    assert [r.details["attempt"] for r in net.records_of("discovery")] == [0, 0, 1]


def test_rediscovery_given_up_keeps_the_route_and_the_next_notify_tries_again() -> None:
    # Chain S(1) - A(2) - BS, up from ~4.5 s. At 10 s S's energy drops to 20.02 % (En_R <=
    # En_th + delta_e = 20.03: eq. 3 fails; the pipe has nothing else) and A loses its
    # telemetry (it keeps forwarding data but forwards no RREQ): the rediscovery started by
    # the next Notify_Source goes unanswered, RREQs 0, 1.2 and 3.6 s after it; given up at
    # 8.4 s (RFC 3561), the flow stays ACTIVE on its route, and the next Notify_Source
    # re-check starts another. The route never breaks; data flows throughout.
    net = RoutingNet("pipe", {1: (3000.0, 1300.0), 2: (3000.0, 600.0)})
    net.run_until(T0)
    net.start_flow(1)
    net.set_energy(1, 10.0, 20.02)
    net.at(10.0, lambda: setattr(net.nodes[2], "telemetry", False))
    net.run_until(14.0)
    (redisc,) = net.records_of("rediscovery")
    assert redisc.details == {"flow": 1, "route": [1, 2, 0], "reason": "energy"}
    t0 = redisc.time_s
    assert 10.0 < t0 <= 12.1
    delivered = net.data_delivered[1]
    net.run_until(t0 + 8.4 - 0.01)
    assert net.routing[1].flow_state(1) == FlowState.REDISCOVERING
    assert not net.records_of("discovery_failed")
    net.run_until(t0 + 8.4 + 0.001)
    (failed,) = net.records_of("discovery_failed")
    assert failed.time_s == pytest.approx(t0 + 8.4)
    assert net.routing[1].flow_state(1) == FlowState.ACTIVE
    assert net.route(1) == (1, 2, 0)
    attempts = [(r.time_s - t0, r.details["attempt"]) for r in net.records_of("discovery")[1:]]
    assert [a for _, a in attempts] == [0, 1, 2]
    assert [t for t, _ in attempts] == pytest.approx([0.0, 1.2, 3.6])
    net.run_until(t0 + 8.4 + 2.1)  # the next Notify_Source (every 2 s) starts another
    assert len(net.records_of("rediscovery")) == 2
    assert not net.records_of("route_break") and not net.link_breaks
    # 2 packets a second reached the BS the whole time.
    assert net.data_delivered[1] - delivered == pytest.approx(2 * (net.now - 14.0), abs=1.0)
    assert net.r(2).counters["rreq_without_telemetry"] >= 3


# --- RFC 3561 retry timing ----------------------------------------------------------------


@pytest.mark.parametrize("scheme", ["aodv", "pipe", "tc-pipe"])
def test_failed_discovery_is_retried_on_the_rfc_3561_schedule(scheme: str) -> None:
    # A lone source: nobody answers. RREQs at NET_TRAVERSAL_TIME x (0, 1, 3) = 0, 1.2, 3.6 s
    # after the start (waits 1.2 x 2^attempt), given up at 8.4 s and started again at once
    # (no hold-off): a gap of 8.4 s between discoveries, not 17 s (7 s plus a 10 s hold-off).
    params = RoutingParams(scheme=scheme)
    net = RoutingNet(scheme, {1: (500.0, 5000.0)}, params=params)
    net.run_until(10.0)
    net.start_flow(1)
    net.run_until(40.0)
    got = net.records_of("discovery", node=1)
    nt = params.net_traversal_time_s
    assert nt == pytest.approx(2 * 0.04 * 15)
    lap = nt * (1 + 2 + 4)
    expected = [10.0 + k * lap + nt * off for k in range(4) for off in (0, 1, 3)]
    expected = [t for t in expected if t <= 40.0]
    assert [r.time_s for r in got] == pytest.approx(expected)
    assert [r.details["attempt"] for r in got] == [0, 1, 2] * 3 + [0, 1, 2][: len(got) - 9]
    failed = [r.time_s for r in net.records_of("discovery_failed", node=1)]
    assert failed == pytest.approx([10.0 + k * lap for k in (1, 2, 3)])


# --- the direction rule toward the BS ----------------------------------------------------

#: S(1) 1500 m north of the BS; nothing in between (the "obstacle gap"). The only path
#: detours east: S -> A(2) (922 m; A is 1581 m from the BS, 81 m farther than S) -> B(3)
#: (900 m; 985 m from the BS) -> BS. S-B is 1421 m, A-BS 1581 m: no shortcut.
GAP = {1: (3000.0, 1700.0), 2: (3900.0, 1500.0), 3: (3900.0, 600.0)}


def test_rreq_goes_round_a_gap_the_strictly_closer_rule_cannot_pass() -> None:
    strict = RoutingNet("pipe", GAP, params=RoutingParams(scheme="pipe", rreq_distance_slack_m=0))
    strict.run_until(T0)
    strict.start_flow(1)
    strict.run_until(T0 + 9.0)
    assert strict.route(1) is None
    assert strict.records_of("discovery_failed")
    # A refuses every RREQ of S (0, 1.2, 3.6 s, and the new discovery at 8.4 s).
    assert strict.r(2).counters["rreq_not_closer"] == len(strict.records_of("discovery")) == 4
    assert strict.data_delivered[1] == 0

    net = RoutingNet("pipe", GAP)
    assert net.params.rreq_distance_slack_m == 250.0
    net.run_until(T0)
    net.start_flow(1)
    net.run_until(T0 + 9.0)
    assert net.route(1) == (1, 2, 3, 0)
    assert not net.records_of("discovery_failed")
    assert net.r(2).counters["rreq_not_closer"] == 0
    assert net.data_delivered[1] > 0
    # AODV floods and finds the same path: the looser rule matches its discovery here.
    aodv = RoutingNet("aodv", GAP)
    aodv.run_until(T0)
    aodv.start_flow(1)
    aodv.run_until(T0 + 9.0)
    assert aodv.route(1) == (1, 2, 3, 0)


def test_slack_still_refuses_copies_heading_away_from_the_bs() -> None:
    # C(2) 300 m farther from the BS than S (beyond the 250 m slack) and in range of S only.
    net = RoutingNet("pipe", {1: (3000.0, 1100.0), 2: (3000.0, 1400.0)})
    net.run_until(T0)
    net.start_flow(1)
    net.run_until(T0 + 0.1)
    assert net.r(2).counters["rreq_not_closer"] == 1
    assert net.route(1) is None or net.route(1) == (1, 0)


# --- link lifetime along loiter circles ----------------------------------------------------


def circle_motion(
    centre: tuple[float, float], r: float, phase: float, omega: float, t: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    a = phase + omega * t
    return centre[0] + r * np.cos(a), centre[1] + r * np.sin(a)


def on_circle(
    centre: tuple[float, float], r: float, phase: float, speed: float
) -> tuple[tuple[float, float], tuple[float, float]]:
    """Position and (counter-clockwise) velocity on a circle."""
    p = (centre[0] + r * math.cos(phase), centre[1] + r * math.sin(phase))
    v = (-speed * math.sin(phase), speed * math.cos(phase))
    return p, v


def test_loitering_pair_that_never_leaves_range_gets_the_cap() -> None:
    # Two target UAVs circling 100 m circles whose centres are 750 m apart: at most 950 m
    # apart, always in range. Straight lines (opposite headings, 40 m/s apart) leave range
    # within seconds.
    ci, cj = (2000.0, 3000.0), (2750.0, 3000.0)
    p_i, v_i = on_circle(ci, 100.0, 0.5 * math.pi, 20.0)  # heading west
    p_j, v_j = on_circle(cj, 100.0, 1.5 * math.pi, 20.0)  # heading east
    straight = link_lifetime(p_i, v_i, p_j, v_j, 1000.0, 300.0)
    assert straight < 30.0
    llt = llt_with_loiter(
        p_i,
        v_i,
        p_j,
        v_j,
        1000.0,
        300.0,
        centre_i=ci,
        loiter_radius_i=100.0,
        centre_j=cj,
        loiter_radius_j=100.0,
    )
    assert llt == 300.0
    # The same through the neighbourhood: a neighbour's Hello announcing its circle.
    hello = Hello(
        node_id=7,
        send_time_s=10.0,
        position=p_j,
        velocity=v_j,
        patch_centre_cell=(27, 30),
        patch=(0,) * 25,
        hop_count=1,
        energy_pct=90.0,
        il=0,
        loiter_centre=cj,
        loiter_radius_m=100.0,
    )
    rec = NeighbourRecord(hello, 10.0, 20.0)
    own = OwnState(p_i, v_i, 90.0, ci, 100.0)
    assert llt_to(own, rec, 10.0, RoutingParams()) == 300.0
    plain = OwnState(p_i, v_i, 90.0)  # own circle not known: a straight line at this end
    assert llt_to(plain, rec, 10.0, RoutingParams()) < 300.0


def test_loitering_pair_llt_matches_the_motion_along_the_circles() -> None:
    # Centres 950 m apart: the pair is 750..1150 m apart as they circle; the LLT is the
    # first time the sampled circular motion exceeds R.
    ci, cj = (2000.0, 3000.0), (2950.0, 3000.0)
    speed, r = 20.0, 150.0
    phase_i, phase_j = 0.3, 2.0
    p_i, v_i = on_circle(ci, r, phase_i, speed)
    p_j, v_j = on_circle(cj, r, phase_j, -speed)  # clockwise
    llt = llt_with_loiter(
        p_i,
        v_i,
        p_j,
        v_j,
        1000.0,
        300.0,
        centre_i=ci,
        loiter_radius_i=r,
        centre_j=cj,
        loiter_radius_j=r,
    )
    t = np.linspace(0.0, 300.0, 300_001)  # 1 ms steps
    xi, yi = circle_motion(ci, r, phase_i, speed / r, t)
    xj, yj = circle_motion(cj, r, phase_j, -speed / r, t)
    out = np.hypot(xi - xj, yi - yj) > 1000.0
    assert out.any()
    truth = float(t[int(np.argmax(out))])
    assert llt == pytest.approx(truth, abs=2e-3)
    assert 0.0 < llt < 300.0
    assert llt != pytest.approx(link_lifetime(p_i, v_i, p_j, v_j, 1000.0, 300.0), abs=0.5)


@pytest.mark.parametrize("speed", [20.0, 40.0])
def test_loitering_end_and_straight_end_match_brute_force_and_are_symmetric(speed: float) -> None:
    # A target UAV circling (r 100 m) and a searcher flying past it on a straight line.
    c = (3000.0, 3000.0)
    p_i, v_i = on_circle(c, 100.0, 1.0, 20.0)
    p_j, v_j = (2500.0, 3400.0), (speed, -0.3 * speed)
    llt = llt_with_loiter(p_i, v_i, p_j, v_j, 1000.0, 300.0, centre_i=c, loiter_radius_i=100.0)
    swapped = llt_with_loiter(p_j, v_j, p_i, v_i, 1000.0, 300.0, centre_j=c, loiter_radius_j=100.0)
    assert llt == swapped
    t = np.linspace(0.0, 300.0, 300_001)
    xi, yi = circle_motion(c, 100.0, 1.0, 20.0 / 100.0, t)
    xj, yj = p_j[0] + v_j[0] * t, p_j[1] + v_j[1] * t
    out = np.hypot(xi - xj, yi - yj) > 1000.0
    truth = float(t[int(np.argmax(out))])
    assert llt == pytest.approx(truth, abs=2e-3)
    # With no circle announced it is the straight-line formula, exactly.
    assert llt_with_loiter(p_i, v_i, p_j, v_j, 1000.0, 300.0) == link_lifetime(
        p_i, v_i, p_j, v_j, 1000.0, 300.0
    )


# --- configuration -----------------------------------------------------------------------


def test_scenario_routing_keys_reach_the_routing_params_and_the_old_key_is_refused() -> None:
    overrides = [
        "routing.node_traversal_time_s=0.05",
        "routing.net_diameter_hops=10",
        "routing.discovery_holdoff_s=2.5",
        "routing.rreq_distance_slack_m=100",
    ]
    r = agent_params_from_scenario(load_scenario(SCENARIOS / "c1.yaml", overrides)).routing
    assert (r.node_traversal_time_s, r.net_diameter_hops) == (0.05, 10)
    assert (r.discovery_holdoff_s, r.rreq_distance_slack_m) == (2.5, 100.0)
    assert r.rrep_wait_s(2) == pytest.approx(2 * 0.05 * 10 * 4)
    with pytest.raises(ScenarioError, match="replaced by RFC 3561's timing"):
        load_scenario(SCENARIOS / "c1.yaml", ["routing.discovery_timeout_s=1.0"])


def test_a_target_uav_tells_its_routing_its_loiter_circle() -> None:
    a = UavAgent(1, AgentParams(), np.random.default_rng(1))
    a.on_telemetry(0.0, Telemetry((2550.0, 1650.0), (20.0, 0.0), 300.0, 80.0))
    own = a.own_state()
    assert own is not None and own.loiter_centre is None and own.loiter_radius_m == 0.0
    a.on_target_seen(0.0, 0, (25, 15))  # loiter 100 m round the target cell's centre
    own = a.own_state()
    assert own is not None
    assert own.loiter_centre == (2550.0, 1550.0) and own.loiter_radius_m == 100.0
    a.commands()  # handed to the autopilot: still the circle it flies
    own = a.own_state()
    assert own is not None and own.loiter_centre == (2550.0, 1550.0)
