"""BS-CAP's gossip rule: the published candidate test on what a UAV has heard, and the
planned-points shares that spread every UAV's next waypoint hop by hop."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from uav_agent.config.enums import BsConnectivity
from uav_agent.core.agent import UavAgent
from uav_agent.core.io import Telemetry
from uav_agent.core.params import AgentParams
from uav_agent.mesh.packet_types import PacketType, peek_type
from uav_agent.mesh.planned_points import PlannedPointsShare
from uav_agent.mobility.bscap import BscapParams, choose_forward_candidate
from uav_agent.mobility.grid import Grid
from uav_agent.mobility.pheromone import PheromoneMap
from uav_agent.mobility.records import OracleView, OwnState, PlannedView

GRID = Grid()


@pytest.mark.parametrize("seed", range(20))
def test_on_the_same_points_the_gossip_rule_decides_as_the_published_one(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(0, 30))
    pts = rng.uniform((0.0, 0.0), (6000.0, 4000.0), size=(n, 2))
    waypoints = {k + 2: (float(x), float(y)) for k, (x, y) in enumerate(pts)}
    own = OwnState(1, (float(rng.uniform(500, 5500)), float(rng.uniform(500, 3500))),
                   float(rng.uniform(0, 2 * math.pi)), 20.0, (0.0, 0.0))  # fmt: skip
    pheromone = PheromoneMap(GRID, 0.006, 0.006)
    pheromone.merge_map(rng.uniform(0.0, 1.0, (GRID.ny, GRID.nx)))
    cell = GRID.clamp_cell(*GRID.cell_of(*own.position))
    decisions = []
    for rule in (BsConnectivity.ORACLE, BsConnectivity.GOSSIP):
        params = BscapParams(connectivity=rule)
        decisions.append(
            choose_forward_candidate(
                own,
                cell,
                [],
                pheromone,
                np.random.default_rng(seed),
                params,
                oracle=OracleView(waypoints) if rule is BsConnectivity.ORACLE else None,
                planned=PlannedView(waypoints) if rule is BsConnectivity.GOSSIP else None,
            )
        )
    assert decisions[0] == decisions[1]


def test_the_gossip_rule_needs_its_view() -> None:
    own = OwnState(1, (3000.0, 2000.0), 0.0, 20.0, (3000.0, 1900.0))
    cell = GRID.clamp_cell(*GRID.cell_of(*own.position))
    with pytest.raises(ValueError, match="gossip"):
        choose_forward_candidate(
            own,
            cell,
            [],
            PheromoneMap(GRID, 0.006, 0.006),
            np.random.default_rng(0),
            BscapParams(connectivity=BsConnectivity.GOSSIP),
        )


def _gossip_params(connectivity: BsConnectivity = BsConnectivity.GOSSIP) -> AgentParams:
    return replace(AgentParams(), mobility_params=BscapParams(connectivity=connectivity))


def test_a_plan_reaches_a_uav_two_hops_away_through_the_shares() -> None:
    # A line of three UAVs 800 m apart (R = 1 km): 1 hears 2, 2 hears 3, 1 never hears 3.
    xs = {1: 1000.0, 2: 1800.0, 3: 2600.0}
    agents = {k: UavAgent(k, _gossip_params(), np.random.default_rng(k)) for k in xs}
    learned: dict[int, float] = {}
    t = 0.0
    while t < 30.0:
        for k, a in agents.items():
            a.on_telemetry(t, Telemetry((xs[k], 2000.0), (0.0, 20.0), 300.0, 80.0))
            if a.get_timer() <= t + 1e-9:
                a.handle_timer(t)
            for f in a.frames_to_send():
                for j in agents:
                    if j != k and abs(xs[j] - xs[k]) <= 1000.0:
                        agents[j].on_frame(t, f.data, k)
        cells = agents[1].planned_map.cells(t) if agents[1].planned_map else {}
        if 3 in cells and 3 not in learned:
            learned[3] = t
        t = round(t + 0.1, 1)
    assert 3 in learned
    # Node 3's plan as node 1 holds it is 3's own announced cell and no older than the limit.
    a1, a3 = agents[1], agents[3]
    assert a1.planned_map is not None
    assert a1.planned_map.cells(t)[3] == a3._planned_cell()
    assert a1.counters["planned_shares_ignored"] == 0
    # News travelled in shares between periodic ones too.
    assert agents[2].counters["planned_shares_triggered"] > 0


def _fly_alone(a: UavAgent, until: float) -> tuple[float, list[PacketType]]:
    """Fly ``a`` north on its own until ``until``: the time it stopped, what it sent."""
    kinds = []
    t = 0.0
    while t < until:
        a.on_telemetry(t, Telemetry((3000.0, 1500.0 + 20 * t), (0.0, 20.0), 300.0, 80.0))
        a.handle_timer(t)
        kinds += [peek_type(f.data) for f in a.frames_to_send()]
        t = a.get_timer()
    return t, kinds


def test_only_the_gossip_rule_sends_or_keeps_shares() -> None:
    a = UavAgent(1, _gossip_params(BsConnectivity.DISTRIBUTED), np.random.default_rng(1))
    assert a.planned_map is None
    t, kinds = _fly_alone(a, 10.0)
    assert PacketType.HELLO in kinds and PacketType.PLANNED_POINTS not in kinds
    a.on_frame(t, PlannedPointsShare(2, ()).encode(), 2)
    assert a.counters["planned_shares_ignored"] == 1


def test_a_gossiping_uav_sends_a_share_with_each_periodic_hello() -> None:
    a = UavAgent(1, _gossip_params(), np.random.default_rng(1))
    _, kinds = _fly_alone(a, 20.0)
    shares = kinds.count(PacketType.PLANNED_POINTS)
    periodic = a.counters["hellos_out"] - a.counters["hellos_triggered"]
    assert shares == periodic > 0


def test_news_of_a_changed_plan_is_passed_on_within_the_rate_limit() -> None:
    from uav_agent.mesh.planned_points import PlannedPoint

    a = UavAgent(1, _gossip_params(), np.random.default_rng(1))
    gap = a.params.neighbours.triggered_gap_s
    t = 0.0
    sent: list[tuple[float, PlannedPointsShare]] = []

    def run(until: float) -> None:
        nonlocal t
        while t < until:
            a.on_telemetry(t, Telemetry((3000.0, 1500.0 + 20 * t), (0.0, 20.0), 300.0, 80.0))
            a.handle_timer(t)
            for f in a.frames_to_send():
                if peek_type(f.data) is PacketType.PLANNED_POINTS:
                    sent.append((t, PlannedPointsShare.decode(f.data)))
            t = min(a.get_timer(), until)
            if t >= until:
                break

    run(10.0)
    # Node 9 reports that node 5 plans cell (4, 4): news, so it goes out within the gap.
    a.on_frame(t, PlannedPointsShare(9, (PlannedPoint(5, (4, 4), 3),)).encode(), 9)
    heard_at = t
    run(t + gap + 0.01)
    carried = [s for s in sent if s[0] >= heard_at and any(e.node_id == 5 for e in s[1].entries)]
    assert carried and carried[0][0] - heard_at <= gap + 1e-9
    # The same report again is no news: no share before the next periodic one.
    before = a.counters["planned_shares_triggered"]
    a.on_frame(t, PlannedPointsShare(9, (PlannedPoint(5, (4, 4), 3),)).encode(), 9)
    run(t + 0.3)
    assert a.counters["planned_shares_triggered"] == before
