"""ConCov mobility: its three terms at hand-worked geometry, omega's weighing, the model's
waypoint, its scenario fields, and (in the engine) that it covers the map.

Expected values are worked by hand in the comments. Forces are ``(east, north)``.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from gcs.engine import SwarmEngine
from uav_agent.config import load_scenario
from uav_agent.config.errors import ScenarioError
from uav_agent.core.params import agent_params_from_scenario
from uav_agent.mobility.concov import (
    LLT_CAP_S,
    ConcovModel,
    ConcovParams,
    ConcovTerms,
    cohesion_force,
    concov_terms,
    exploration_force,
    link_lifetime,
    parent_of,
    separation_force,
)
from uav_agent.mobility.grid import Grid, Vec2
from uav_agent.mobility.pheromone import PheromoneMap
from uav_agent.mobility.records import NeighbourView, OwnState, Reason

GRID = Grid()
DEFAULTS = Path(__file__).resolve().parents[2] / "scenarios" / "defaults.yaml"
# The shapes the hand-worked numbers below assume, spelled out so that a recalibration of
# the defaults does not silently change what these tests check.
P = ConcovParams(
    omega=0.5,
    explore_directions=16,
    explore_ranges_m=(200.0, 400.0, 600.0),
    explore_persistence=0.2,
    separation_m=400.0,
    separation_gain=1.0,
    edge_range_m=200.0,
    edge_gain=2.0,
    cohesion_on_fraction=0.8,
    cohesion_llt_s=10.0,
    cohesion_gain=2.0,
    avoidance_enabled=False,
)
CENTRE: Vec2 = (3000.0, 3000.0)
NORTH, EAST, WEST = 0.0, math.pi / 2, -math.pi / 2


def rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


def pheromone(fill: float) -> PheromoneMap:
    return PheromoneMap(GRID, values=np.full(GRID.shape, fill))


def nb(node_id: int, position: Vec2, hop: int | None, velocity: Vec2 = (0.0, 0.0)) -> NeighbourView:
    return NeighbourView(node_id, position, velocity, 0.0, position, hop)


# --- exploration ----------------------------------------------------------------------------


def test_exploration_picks_the_unvisited_direction() -> None:
    # All visited but cells ix 31..36 on rows iy 29..30 (e 3100-3700, n 2900-3100). The
    # east ray reads (3200|3400|3600, 3000): novelty 1, score 1 + 0.2 cos 90 = 1. Next best,
    # 67.5 deg: its points sit at n 3077, 3153, 3230, only the first unvisited: novelty 1/3,
    # score 0.33 + 0.2 x 0.38 = 0.41. The UAV heads north, so the bias does not explain it.
    values = np.ones(GRID.shape)
    values[29:31, 31:37] = 0.0
    e = exploration_force(
        OwnState(0, CENTRE, NORTH, 20.0), PheromoneMap(GRID, values=values), P, rng()
    )
    assert e == pytest.approx((1.0, 0.0), abs=1e-12)


def test_exploration_holds_its_line_over_uniform_ground_and_stops_on_visited_ground() -> None:
    # Every ray equally new: the heading bias decides; the east ray is the heading's.
    e = exploration_force(OwnState(0, CENTRE, EAST, 20.0), pheromone(0.0), P, rng())
    assert e == pytest.approx((1.0, 0.0), abs=1e-12)
    # Every ray fully visited: no drive at all.
    assert exploration_force(OwnState(0, CENTRE, EAST, 20.0), pheromone(1.0), P, rng()) == (
        0.0,
        0.0,
    )


def test_exploration_counts_off_map_points_as_visited() -> None:
    # 100 m from the west edge, heading west over a fresh map: the three west-ray points are
    # off the map (novelty 0, score 0 + 0.2 x 1), so north and south (novelty 1, score
    # 1 + 0.2 x 0) tie and the generator breaks the tie; the heading is never taken.
    own = OwnState(0, (100.0, 3000.0), WEST, 20.0)
    picks = {exploration_force(own, pheromone(0.0), P, rng(s)) for s in range(8)}
    rounded = {(round(x, 9), round(y, 9)) for x, y in picks}
    assert rounded <= {(0.0, 1.0), (0.0, -1.0)}


# --- separation -----------------------------------------------------------------------------


def test_separation_magnitude_at_a_given_distance() -> None:
    # 100 m east: 1 x (1 - 100 / 400) = 0.75, westward.
    assert separation_force(CENTRE, [(3100.0, 3000.0)], GRID, P) == pytest.approx((-0.75, 0.0))
    # Add one 300 m north: 0.25 southward; one 500 m away adds nothing.
    s = separation_force(CENTRE, [(3100.0, 3000.0), (3000.0, 3300.0), (3500.0, 3000.0)], GRID, P)
    assert s == pytest.approx((-0.75, -0.25))
    # A coincident neighbour has no direction: it adds nothing.
    assert separation_force(CENTRE, [CENTRE], GRID, P) == (0.0, 0.0)


def test_separation_from_the_map_edges() -> None:
    # 50 m from the west edge: 2 x (1 - 50 / 200) = 1.5 east; 150 m from the north edge:
    # 2 x (1 - 150 / 200) = 0.5 south.
    assert separation_force((50.0, 5850.0), [], GRID, P) == pytest.approx((1.5, -0.5))


# --- cohesion -------------------------------------------------------------------------------


def test_link_lifetime_formula() -> None:
    # Flying straight away at 20 m/s from 900 m: (1000 - 900) / 20 = 5 s.
    assert link_lifetime(
        (0.0, 0.0), (-20.0, 0.0), (900.0, 0.0), (0.0, 0.0), 1000.0
    ) == pytest.approx(5.0)
    # Crossing at 20 m/s, 600 m abeam: sqrt(1000^2 - 600^2) / 20 = 40 s.
    assert link_lifetime(
        (0.0, 0.0), (0.0, 20.0), (600.0, 0.0), (0.0, 0.0), 1000.0
    ) == pytest.approx(40.0)
    # Moving together: capped; out of range already: 0.
    assert link_lifetime((0.0, 0.0), (5.0, 0.0), (10.0, 0.0), (5.0, 0.0), 1000.0) == LLT_CAP_S
    assert link_lifetime((0.0, 0.0), (0.0, 0.0), (1001.0, 0.0), (0.0, 0.0), 1000.0) == 0.0


def test_parent_is_the_nearest_lowest_hop_neighbour() -> None:
    own = OwnState(0, CENTRE, NORTH, 20.0)
    nbs = [
        nb(1, (3100.0, 3000.0), None),  # nearest, but no route
        nb(2, (3300.0, 3000.0), 2),
        nb(3, (3900.0, 3000.0), 1),
        nb(4, (3000.0, 3600.0), 1),  # hop 1 and nearer than node 3
    ]
    parent = parent_of(0.0, own, nbs)
    assert parent is not None and parent.node_id == 4
    assert parent_of(0.0, own, nbs[:1]) is None


def test_cohesion_is_zero_below_the_threshold() -> None:
    # Parent 700 m east (0.7 R < 0.8 R); flying north past it the link lasts
    # sqrt(1000^2 - 700^2) / 20 = 35.7 s > 10 s: no cohesion at all.
    own = OwnState(0, CENTRE, NORTH, 20.0)
    assert cohesion_force(0.0, own, nb(1, (3700.0, 3000.0), 1), P) == (0.0, 0.0)
    assert cohesion_force(0.0, own, None, P) == (0.0, 0.0)


def test_cohesion_near_the_range_limit() -> None:
    own = OwnState(0, CENTRE, NORTH, 20.0)
    # 950 m east: ramp (950 - 800) / 200 = 0.75 -> 2 x 0.75 = 1.5 toward it (the LLT,
    # sqrt(1000^2 - 950^2) / 20 = 15.6 s, is above 10 s and adds nothing).
    assert cohesion_force(0.0, own, nb(1, (3950.0, 3000.0), 1), P) == pytest.approx((1.5, 0.0))
    # 900 m east, flying away west at 40 m/s: distance ramp 0.5, but the link lasts
    # 100 / 40 = 2.5 s -> 1 - 2.5 / 10 = 0.75 wins: 1.5 toward it.
    fleeing = OwnState(0, CENTRE, WEST, 40.0)
    parent = nb(1, (3900.0, 3000.0), 1)
    assert cohesion_force(0.0, fleeing, parent, P) == pytest.approx((1.5, 0.0))
    # With the lifetime term off, only the distance ramp: 2 x 0.5 = 1.0.
    no_llt = dataclasses.replace(P, cohesion_llt_s=0.0)
    assert cohesion_force(0.0, fleeing, parent, no_llt) == pytest.approx((1.0, 0.0))
    # At and beyond R the ramp is full: 2.
    assert cohesion_force(0.0, own, nb(1, (3000.0, 4100.0), 1), P) == pytest.approx((0.0, 2.0))


def test_cohesion_takes_a_loitering_neighbour_at_its_circle_centre() -> None:
    # The Hello puts node 1 at (3950, 3100), on its circle around (3950, 3000): cohesion
    # measures the 950 m to the centre -> 1.5 east (to (3950, 3100) it would point north too).
    own = OwnState(0, CENTRE, NORTH, 20.0)
    circling = NeighbourView(
        1,
        (3950.0, 3100.0),
        (20.0, 0.0),
        0.0,
        None,
        1,
        loiter_centre=(3950.0, 3000.0),
        loiter_radius_m=100.0,
    )
    assert cohesion_force(0.0, own, circling, P) == pytest.approx((1.5, 0.0))


# --- omega and the model --------------------------------------------------------------------


def scene(omega: float) -> ConcovTerms:
    # Heading east over a fresh map: E = (1, 0). An unrouted neighbour 100 m north:
    # S = (0, -0.75). The parent (hop 1) 950 m west while flying east at 20 m/s: distance
    # ramp 0.75, LLT 50 / 20 = 2.5 s -> 0.75 as well: C = (-1.5, 0).
    own = OwnState(0, CENTRE, EAST, 20.0)
    nbs = [nb(1, (3000.0, 3100.0), None), nb(2, (2050.0, 3000.0), 1)]
    return concov_terms(0.0, own, nbs, pheromone(0.0), dataclasses.replace(P, omega=omega), rng())


def test_omega_weighs_cohesion_against_exploration_plus_separation() -> None:
    t = scene(0.5)
    assert t.exploration == pytest.approx((1.0, 0.0), abs=1e-12)
    assert t.separation == pytest.approx((0.0, -0.75))
    assert t.cohesion == pytest.approx((-1.5, 0.0))
    assert t.parent == 2
    # 0.5 x (1, -0.75) + 0.5 x (-1.5, 0) = (-0.25, -0.375).
    assert t.resultant == pytest.approx((-0.25, -0.375))
    # omega 0: exploration + separation only; omega 1: cohesion only.
    assert scene(0.0).resultant == pytest.approx((1.0, -0.75))
    assert scene(1.0).resultant == pytest.approx((-1.5, 0.0))


def test_model_flies_lookahead_along_the_resultant() -> None:
    own = OwnState(0, CENTRE, EAST, 20.0)
    nbs = [nb(1, (3000.0, 3100.0), None), nb(2, (2050.0, 3000.0), 1)]
    d = ConcovModel(P).next_waypoint(0.0, own, nbs, pheromone(0.0), rng())
    # (-0.25, -0.375) has length 0.4507: 200 m along it is (-110.9, -166.4).
    assert d.reason == Reason.POTENTIAL_FIELD
    assert d.waypoint == pytest.approx((3000.0 - 110.94, 3000.0 - 166.41), abs=0.01)


def test_model_holds_its_heading_when_no_force_acts() -> None:
    # Fully visited ground, nobody near, far from the edges: E = S = C = 0.
    own = OwnState(0, CENTRE, EAST, 20.0)
    d = ConcovModel(P).next_waypoint(0.0, own, [], pheromone(1.0), rng())
    assert d.reason == Reason.HOLD_HEADING and d.waypoint == pytest.approx((3200.0, 3000.0))


def test_params_validation() -> None:
    for bad in (
        {"omega": 1.5},
        {"separation_m": 0.0},
        {"explore_directions": 0},
        {"explore_ranges_m": ()},
        {"cohesion_on_fraction": 1.0},
        {"cohesion_gain": -1.0},
    ):
        with pytest.raises(ValueError):
            ConcovParams(**bad)


# --- scenario fields ------------------------------------------------------------------------


def test_scenario_fields_reach_the_model() -> None:
    s = load_scenario(
        DEFAULTS,
        [
            "routing.scheme=concov-pipe",
            "mobility.concov_cohesion_gain=1.5",
            "mobility.concov_cohesion_on_fraction=0.7",
            "mobility.concov_explore_ranges_m=[100,300]",
            "mobility.concov_separation_m=350",
        ],
    )
    p = agent_params_from_scenario(s).mobility_params
    assert isinstance(p, ConcovParams)
    assert (p.cohesion_gain, p.cohesion_on_fraction, p.separation_m) == (1.5, 0.7, 350.0)
    assert p.explore_ranges_m == (100.0, 300.0)


def test_the_old_attraction_field_names_its_replacement() -> None:
    with pytest.raises(ScenarioError, match=r"replaced by mobility\.concov_cohesion_on_fraction"):
        load_scenario(DEFAULTS, ["mobility.concov_attract_fraction=0.6"])


# --- behaviour (engine, in-process) ---------------------------------------------------------


def test_concov_covers_more_than_half_the_map_by_3000_s() -> None:
    # 30 UAVs, no targets (so no flows). Coverage since t = 0 never falls, so more than half
    # by 1000 s implies more than half by 3000 s, at a third of the cost. Measured at 1000 s:
    # 80-84 % (seeds 1-3, with the C1 target); the earlier ConCov without exploration stopped
    # at 22 % for good, and a cohesion gain of 2 holds the swarm in one blob at 46 %.
    scenario = load_scenario(
        DEFAULTS,
        [
            "swarm.uavs=30",
            "run.duration_s=1000",
            "run.metrics_start_s=0",
            "run.metrics_end_s=1000",
            "targets.set=null",
            "targets.positions_m=[]",
            "routing.scheme=concov-pipe",
        ],
    )
    m = SwarmEngine(scenario, 1).run().metrics
    times, percent = m.coverage_curve
    assert float(np.interp(1000.0, times, percent)) > 50.0
