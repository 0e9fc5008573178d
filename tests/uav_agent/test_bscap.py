"""BS-CAP selection, its connectivity terms, collision avoidance, random waypoint and the
registry (ConCov: test_concov.py). Expected values are worked by hand in the comments."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uav_agent.config.enums import BsConnectivity
from uav_agent.mobility.bscap import BscapModel, BscapParams, pick_best, select_waypoint
from uav_agent.mobility.collision import AvoidanceParams, avoidance_waypoint
from uav_agent.mobility.connectivity import (
    alpha_weight,
    degree_and_local_bs_connected,
    link_weight,
    local_bs_connected,
    oracle_bs_connected,
    weighted_degree,
)
from uav_agent.mobility.grid import Cell, Grid, Vec2
from uav_agent.mobility.pheromone import PheromoneMap
from uav_agent.mobility.random_waypoint import RandomWaypointModel, RandomWaypointParams
from uav_agent.mobility.records import NeighbourView, OracleView, OwnState, Reason
from uav_agent.mobility.registry import (
    MobilityModel,
    available_models,
    create_mobility_model,
)
from uav_agent.mobility.sectors import candidate_cell, forward_sectors, sector_of_heading

R = 1000.0
GRID = Grid()
# Hand-worked distances below use the full range R (no margin from planned points).
NO_AVOID = BscapParams(avoidance_enabled=False, planned_range_fraction=1.0)


def rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


def nb(
    node_id: int,
    planned: Vec2,
    hop: int | None,
    position: Vec2 | None = None,
    velocity: Vec2 = (0.0, 0.0),
) -> NeighbourView:
    return NeighbourView(
        node_id=node_id,
        position=planned if position is None else position,
        velocity=velocity,
        fix_time_s=0.0,
        next_waypoint=planned,
        hop_count=hop,
        # A neighbour with a route plans one too (its planned point reaches its parent's):
        # the distributed rule then counts exactly the neighbours the one-hop rule counts.
        planned_hop_count=hop,
    )


def arrived(pos: Vec2, heading_deg: float, node_id: int = 0) -> OwnState:
    """A UAV at its waypoint (so it must choose a new one)."""
    return OwnState(node_id, pos, math.radians(heading_deg), 20.0, waypoint=pos)


def centre(cell: Cell) -> Vec2:
    return GRID.cell_centre(*cell)


# --- sectors and candidates -------------------------------------------------------------


@pytest.mark.parametrize(
    ("heading_deg", "sector"),
    [
        (0.0, 0),
        (22.4, 0),
        (22.5, 1),  # sectors are [45k - 22.5, 45k + 22.5)
        (45.0, 1),
        (90.0, 2),
        (135.0, 3),
        (180.0, 4),
        (225.0, 5),
        (270.0, 6),
        (315.0, 7),
        (337.4, 7),
        (337.5, 0),
        (-10.0, 0),
        (370.0, 0),
    ],
)
def test_sector_of_heading(heading_deg: float, sector: int) -> None:
    assert sector_of_heading(math.radians(heading_deg)) == sector


# From cell (30, 30), two cells away; order -90, -45, 0, +45, +90 degrees.
W, NW, N, NE = (28, 30), (28, 32), (30, 32), (32, 32)
E, SE, S, SW = (32, 30), (32, 28), (30, 28), (28, 28)
EXPECTED_CANDIDATES: dict[int, list[Cell]] = {
    0: [W, NW, N, NE, E],
    1: [NW, N, NE, E, SE],
    2: [N, NE, E, SE, S],
    3: [NE, E, SE, S, SW],
    4: [E, SE, S, SW, W],
    5: [SE, S, SW, W, NW],
    6: [S, SW, W, NW, N],
    7: [SW, W, NW, N, NE],
}


@pytest.mark.parametrize("sector", range(8))
def test_candidates_for_every_heading_sector(sector: int) -> None:
    heading = math.radians(45.0 * sector)
    cells = [candidate_cell((30, 30), s) for s in forward_sectors(heading)]
    assert cells == EXPECTED_CANDIDATES[sector]
    # The same five, with their centres, appear in the decision record.
    d = select_waypoint(
        0.0, arrived(centre((30, 30)), 45.0 * sector), [], PheromoneMap(GRID), rng(), NO_AVOID
    )
    assert [c.cell for c in d.candidates] == EXPECTED_CANDIDATES[sector]
    assert [c.point for c in d.candidates] == [centre(c) for c in EXPECTED_CANDIDATES[sector]]
    assert d.waypoint in [centre(c) for c in EXPECTED_CANDIDATES[sector]]


# --- weights ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("deg", "alpha"),
    [
        (0.0, 0.0),
        (0.75, 0.5),  # deg / beta
        (1.5, 1.0),  # = beta
        (2.0, 1.0),
        (3.0, 1.0),
        (4.0, 2.0 / 3.0),  # 1 - (4 - 3) / 3
        (5.0, 1.0 / 3.0),
        (6.0, 1.0 / 3.0),
        (50.0, 1.0 / 3.0),
    ],
)
def test_alpha_at_breakpoints(deg: float, alpha: float) -> None:
    assert alpha_weight(deg, 1.5) == pytest.approx(alpha)


def test_alpha_with_large_beta_ramps_up_to_beta() -> None:
    assert alpha_weight(3.5, 4.0) == pytest.approx(3.5 / 4.0)


def test_weighted_degree_at_half_point_eight_and_one_point_one_r() -> None:
    # w(0.5 R) = 1; w(0.8 R) = 2.5 (1 - 0.8) = 0.5; w(1.1 R) = 0.
    np.testing.assert_allclose(
        link_weight(np.array([0.5 * R, 0.8 * R, 1.1 * R]), R), [1.0, 0.5, 0.0]
    )
    assert link_weight(0.6 * R, R) == pytest.approx(1.0)  # continuous at 0.6 R
    assert link_weight(R, R) == pytest.approx(0.0)
    cand = [(0.0, 0.0)]
    planned = [(0.5 * R, 0.0), (0.0, 0.8 * R), (-1.1 * R, 0.0)]
    assert weighted_degree(cand, planned, R)[0] == pytest.approx(1.5)
    assert weighted_degree(cand, [], R)[0] == 0.0


# --- BS-connectivity --------------------------------------------------------------------

BS: Vec2 = (3000.0, 200.0)


def test_local_rule_connected_within_r_of_bs() -> None:
    got = local_bs_connected([(3000.0, 1200.0), (3000.0, 1200.1)], [], BS, R)
    assert got.tolist() == [True, False]  # exactly R counts


def test_local_rule_via_routed_neighbour_only() -> None:
    cand = [(3000.0, 3000.0)]
    routed = nb(1, (3000.0, 2100.0), hop=2)  # 900 m from the candidate, has a route
    unrouted = nb(2, (3000.0, 2100.0), hop=None)  # same place, no route
    assert local_bs_connected(cand, [routed], BS, R).tolist() == [True]
    assert local_bs_connected(cand, [unrouted], BS, R).tolist() == [False]
    far = nb(3, (3000.0, 1900.0), hop=1)  # 1100 m away
    assert local_bs_connected(cand, [far], BS, R).tolist() == [False]


def test_oracle_rule_follows_a_chain_of_waypoints() -> None:
    # BS (3000, 200) - A (3000, 1100) - B (3000, 2000): hops of 900 m. A candidate at
    # (3000, 2900) is 900 m from B, so connected; without A the chain is cut.
    cand = [(3000.0, 2900.0), (3000.0, 3100.0)]
    chain = OracleView({1: (3000.0, 1100.0), 2: (3000.0, 2000.0), 0: (3000.0, 3000.0)})
    got = oracle_bs_connected(cand, own_id=0, oracle=chain, bs_position=BS, radio_range_m=R)
    assert got.tolist() == [True, False]  # own entry (id 0) is ignored: 3100 is 1100 m from B
    cut = OracleView({2: (3000.0, 2000.0)})
    assert oracle_bs_connected(cand, 0, cut, BS, R).tolist() == [False, False]


def test_oracle_flag_needs_oracle_view() -> None:
    params = BscapParams(connectivity=BsConnectivity.ORACLE, avoidance_enabled=False)
    with pytest.raises(ValueError):
        select_waypoint(0.0, arrived((3050.0, 3050.0), 0.0), [], PheromoneMap(GRID), rng(), params)
    view = OracleView({1: (3050.0, 2300.0), 2: (3050.0, 1400.0), 3: (3050.0, 600.0)})
    d = select_waypoint(
        0.0, arrived((3050.0, 3050.0), 0.0), [], PheromoneMap(GRID), rng(), params, oracle=view
    )
    # The chain BS - 600 - 1400 - 2300 (hops of 400-900 m) reaches every candidate.
    assert all(c.bs_connected for c in d.candidates)


# --- selection --------------------------------------------------------------------------


def block(values: np.ndarray, xs: range, ys: range, v: float) -> None:
    values[ys.start : ys.stop, xs.start : xs.stop] = v


def test_best_connected_beats_a_higher_scoring_unconnected_candidate() -> None:
    # Own cell (30, 30), heading north: W, NW, N, NE, E.
    # nb1 (route, hop 2) plans (4150, 3050): E is 900 m away (w 0.25), NE 922 m (w 0.195);
    #   only E and NE are BS-connected.
    # nb2 (no route) plans the N centre (3050, 3250): W, NW, N, NE, E all within 0.6 R (w 1).
    # deg: W = NW = N = 1 -> alpha 2/3; NE = 1.195 -> 0.797; E = 1.25 -> 0.833.
    # Pheromone 0.9 around E and NE; N reads 3 x 0.9 / 12 = 0.225.
    # Scores: N = 0.667 x 0.775 = 0.52 (best, unconnected); E = 0.0833 > NE = 0.0797.
    values = np.zeros(GRID.shape)
    block(values, range(31, 34), range(29, 34), 0.9)
    pher = PheromoneMap(GRID, values=values)
    neighbours = [nb(1, (4150.0, 3050.0), hop=2), nb(2, (3050.0, 3250.0), hop=None)]
    d = select_waypoint(0.0, arrived(centre((30, 30)), 0.0), neighbours, pher, rng(), NO_AVOID)
    assert d.reason == Reason.BEST_CONNECTED
    assert d.waypoint == centre(E)
    by_cell = {c.cell: c for c in d.candidates}
    assert by_cell[N].score > by_cell[E].score and not by_cell[N].bs_connected
    assert [c.cell for c in d.candidates if c.bs_connected] == [NE, E]
    assert by_cell[E].degree == pytest.approx(1.25)
    assert by_cell[N].pheromone == pytest.approx(0.225)
    assert by_cell[E].score == pytest.approx((1.25 / 1.5) * 0.1)


def test_no_connected_candidate_steers_toward_lowest_hop_neighbour() -> None:
    # Routed neighbours 1250 m south, out of R of every candidate: hop 3 to the SW side
    # (2900, 1800), hop 5 to the SE side (3200, 1800). Steer toward the hop-3 one:
    # W (2850, 3050) is 1251 m from it, E (3250, 3050) 1298 m -> W.
    neighbours = [nb(5, (3200.0, 1800.0), hop=5), nb(3, (2900.0, 1800.0), hop=3)]
    d = select_waypoint(
        0.0, arrived(centre((30, 30)), 0.0), neighbours, PheromoneMap(GRID), rng(), NO_AVOID
    )
    assert not any(c.bs_connected for c in d.candidates)
    assert d.reason == Reason.STEER_TO_ROUTE
    assert d.waypoint == centre(W)


def test_no_route_at_all_takes_best_score_or_steers_to_bs() -> None:
    # One unrouted neighbour planning (3050, 3450): every candidate within 0.6 R, deg 1.
    # Pheromone 1 everywhere except a clear patch around NW -> NW has the best score.
    values = np.ones(GRID.shape)
    block(values, range(27, 30), range(31, 34), 0.0)
    pher = PheromoneMap(GRID, values=values)
    neighbours = [nb(9, (3050.0, 3450.0), hop=None)]
    d = select_waypoint(0.0, arrived(centre((30, 30)), 0.0), neighbours, pher, rng(), NO_AVOID)
    assert d.reason == Reason.NO_ROUTE_BEST
    assert d.waypoint == centre(NW)
    # Optionally head home instead: W (2854 m from the BS) is nearer than E (2861 m).
    home = BscapParams(avoidance_enabled=False, return_to_bs_without_route=True)
    d2 = select_waypoint(0.0, arrived(centre((30, 30)), 0.0), neighbours, pher, rng(), home)
    assert d2.reason == Reason.STEER_TO_BS
    assert d2.waypoint == centre(W)


def test_off_map_candidates_never_chosen() -> None:
    # Cell (0, 30) heading west: S (0, 28), SW, W, NW off the map, N (0, 32). All scores
    # are 0 (no neighbours), so every pick is a tie; it must still be S or N.
    own = arrived(centre((0, 30)), 270.0)
    picks = set()
    for seed in range(40):
        d = select_waypoint(0.0, own, [], PheromoneMap(GRID), rng(seed), NO_AVOID)
        picks.add(d.waypoint)
        assert [c.in_map for c in d.candidates] == [True, False, False, False, True]
    assert picks == {centre((0, 28)), centre((0, 32))}


def test_off_map_candidates_never_chosen_even_when_bs_connected() -> None:
    # Cell (30, 0) next to the BS, heading south (50 m from the edge: no edge rule).
    # Candidates E (32, 0), SE, S, SW (off the map) and W (28, 0) are all within R of the
    # BS; with no neighbours every score is 0, so the pick is a tie: still E or W.
    own = arrived(centre((30, 0)), 180.0)
    picks = set()
    for seed in range(40):
        d = select_waypoint(0.0, own, [], PheromoneMap(GRID), rng(seed), NO_AVOID)
        assert d.reason == Reason.BEST_CONNECTED
        assert all(c.bs_connected for c in d.candidates)
        picks.add(d.waypoint)
    assert picks == {centre((32, 0)), centre((28, 0))}


def test_all_forward_candidates_off_map_falls_back_to_eight_directions() -> None:
    # Corner cell (0, 0) heading SW: SE, S, SW, W, NW are all off the map.
    d = select_waypoint(
        0.0, arrived(centre((0, 0)), 225.0), [], PheromoneMap(GRID), rng(), NO_AVOID
    )
    assert d.reason == Reason.NO_FORWARD_CANDIDATE
    assert d.waypoint in {centre((0, 2)), centre((2, 2)), centre((2, 0))}


def test_ties_are_broken_by_the_generator() -> None:
    # Start in the middle of an empty map: all eight directions tie.
    own = OwnState(0, centre((30, 30)), 0.0, 20.0, waypoint=None)
    first = select_waypoint(0.0, own, [], PheromoneMap(GRID), rng(7), NO_AVOID).waypoint
    again = select_waypoint(0.0, own, [], PheromoneMap(GRID), rng(7), NO_AVOID).waypoint
    assert first == again
    seen = {
        select_waypoint(0.0, own, [], PheromoneMap(GRID), rng(s), NO_AVOID).waypoint
        for s in range(200)
    }
    assert len(seen) == 8


def test_keep_current_waypoint_until_within_acceptance_radius() -> None:
    own = OwnState(0, (3000.0, 3000.0), 0.0, 20.0, waypoint=(3000.0, 3051.0))
    d = select_waypoint(0.0, own, [], PheromoneMap(GRID), rng(), NO_AVOID)
    assert d.reason == Reason.KEEP and d.waypoint == (3000.0, 3051.0)
    own_close = OwnState(0, (3000.0, 3000.0), 0.0, 20.0, waypoint=(3000.0, 3049.0))
    assert (
        select_waypoint(0.0, own_close, [], PheromoneMap(GRID), rng(), NO_AVOID).reason
        != Reason.KEEP
    )


# --- start and edge rules ---------------------------------------------------------------


def test_start_takes_least_pheromone_of_all_eight() -> None:
    # Cell (30, 30); pheromone 1 except around the SE candidate (32, 28), which reads 0.
    values = np.ones(GRID.shape)
    block(values, range(31, 34), range(27, 30), 0.0)
    own = OwnState(0, centre((30, 30)), 0.0, 20.0, waypoint=None)
    d = select_waypoint(0.0, own, [], PheromoneMap(GRID, values=values), rng(), NO_AVOID)
    assert d.reason == Reason.START
    assert len(d.candidates) == 8
    assert d.waypoint == centre(SE)  # a reversal-free rule would never offer SE heading north


def test_edge_rule_when_within_margin_and_heading_out() -> None:
    # 20 m from the south edge, heading south. Own cell (30, 0). Pheromone 1 except around
    # NE (32, 2), which reads 0: NE wins; S, SE, SW are off the map.
    values = np.ones(GRID.shape)
    block(values, range(31, 34), range(1, 4), 0.0)
    pher = PheromoneMap(GRID, values=values)
    own = OwnState(0, (3050.0, 20.0), math.pi, 20.0, waypoint=(3050.0, -200.0))
    d = select_waypoint(0.0, own, [], pher, rng(), NO_AVOID)
    assert d.reason == Reason.EDGE
    assert d.waypoint == centre((32, 2))
    assert [c.in_map for c in d.candidates] == [True, True, True, False, False, False, True, True]


def test_edge_rule_not_applied_when_heading_inward() -> None:
    own = OwnState(0, (3050.0, 20.0), 0.0, 20.0, waypoint=(3050.0, 250.0))
    d = select_waypoint(0.0, own, [], PheromoneMap(GRID), rng(), NO_AVOID)
    assert d.reason == Reason.KEEP


def test_edge_rule_not_applied_outside_margin() -> None:
    own = OwnState(0, (3050.0, 45.0), math.pi, 20.0, waypoint=(3050.0, -200.0))
    assert select_waypoint(0.0, own, [], PheromoneMap(GRID), rng(), NO_AVOID).reason == Reason.KEEP


# --- mask -------------------------------------------------------------------------------


def test_mask_attracts_toward_masked_cells() -> None:
    # Uniform pheromone 0.5 and one routed neighbour at the own position: all candidates
    # tie unmasked. Masking around W makes its pheromone 0, so W wins.
    pher = PheromoneMap(GRID, values=np.full(GRID.shape, 0.5))
    neighbours = [nb(1, centre((30, 30)), hop=1)]
    mask = np.zeros(GRID.shape, dtype=np.bool_)
    block(mask, range(27, 30), range(29, 32), True)
    d = select_waypoint(
        0.0, arrived(centre((30, 30)), 0.0), neighbours, pher, rng(), NO_AVOID, mask=mask
    )
    assert d.reason == Reason.BEST_CONNECTED
    assert d.waypoint == centre(W)
    assert d.candidates[0].pheromone == 0.0


# --- collision avoidance ----------------------------------------------------------------


def test_head_on_neighbour_breaks_right() -> None:
    # Own at (3000, 3000) north at 20 m/s; neighbour 200 m ahead flying south at 20 m/s.
    # In 1 s: 3020 vs 3180 -> 160 m < 280 m. Head-on: 60 m right (east) + 60 m ahead.
    own = OwnState(0, (3000.0, 3000.0), 0.0, 20.0, waypoint=(3000.0, 3500.0))
    other = nb(4, (3000.0, 2000.0), hop=1, position=(3000.0, 3200.0), velocity=(0.0, -20.0))
    d = select_waypoint(0.0, own, [other], PheromoneMap(GRID), rng(), BscapParams())
    assert d.reason == Reason.AVOID_COLLISION and d.avoided_node == 4
    assert d.waypoint == pytest.approx((3060.0, 3060.0))


def test_neighbour_ahead_left_pushes_right_and_vice_versa() -> None:
    own = OwnState(0, (3000.0, 3000.0), 0.0, 20.0)
    left = nb(1, (0.0, 0.0), hop=1, position=(2900.0, 3200.0))
    right = nb(2, (0.0, 0.0), hop=1, position=(3100.0, 3200.0))
    params = AvoidanceParams()
    a = avoidance_waypoint(0.0, own, [left], params)
    b = avoidance_waypoint(0.0, own, [right], params)
    assert a is not None and a.waypoint == pytest.approx((3060.0, 3060.0))
    assert b is not None and b.waypoint == pytest.approx((2940.0, 3060.0))


def test_no_avoidance_when_far_or_disabled() -> None:
    own = OwnState(0, (3000.0, 3000.0), 0.0, 20.0)
    far = nb(1, (0.0, 0.0), hop=1, position=(3000.0, 3400.0))  # 380 m after 1 s
    assert avoidance_waypoint(0.0, own, [far], AvoidanceParams()) is None
    near = nb(1, (0.0, 0.0), hop=1, position=(3000.0, 3100.0))
    assert avoidance_waypoint(0.0, own, [near], AvoidanceParams(enabled=False)) is None


def test_avoidance_dead_reckons_neighbour_from_its_fix_time() -> None:
    # The Hello is 10 s old: a neighbour then at (3000, 3600) flying south at 30 m/s is
    # predicted at 3600 - 30 x 11 = 3270 at now + 1 s, 250 m from own (3000, 3020).
    own = OwnState(0, (3000.0, 3000.0), 0.0, 20.0)
    stale = NeighbourView(1, (3000.0, 3600.0), (0.0, -30.0), 0.0, None, 1)
    a = avoidance_waypoint(10.0, own, [stale], AvoidanceParams())
    assert a is not None and a.predicted_separation_m == pytest.approx(250.0)


# --- random waypoint (ConCov: test_concov.py) ----------------------------------------


def test_random_waypoint_draws_cell_centres_deterministically() -> None:
    model = RandomWaypointModel(RandomWaypointParams(avoidance_enabled=False))
    own = OwnState(0, (3000.0, 3000.0), 0.0, 20.0)
    a = model.next_waypoint(0.0, own, [], PheromoneMap(GRID), rng(3))
    b = model.next_waypoint(0.0, own, [], PheromoneMap(GRID), rng(3))
    assert a == b and a.reason == Reason.RANDOM
    ix, iy = GRID.cell_of(*a.waypoint)
    assert GRID.cell_in_map(ix, iy) and a.waypoint == GRID.cell_centre(ix, iy)
    going = OwnState(0, (3000.0, 3000.0), 0.0, 20.0, waypoint=(100.0, 100.0))
    assert model.next_waypoint(0.0, going, [], PheromoneMap(GRID), rng(3)).reason == Reason.KEEP


# --- registry ---------------------------------------------------------------------------


def test_registry_names_and_construction() -> None:
    assert available_models() == ("bs-cap", "concov", "random-waypoint")
    for name in available_models():
        model: MobilityModel = create_mobility_model(name)
        assert model.name == name
    tuned = create_mobility_model("bs-cap", BscapParams(beta=2.5))
    assert isinstance(tuned, BscapModel) and tuned.params.beta == 2.5


def test_registry_rejects_unknown_name_and_wrong_params() -> None:
    with pytest.raises(KeyError, match="known: bs-cap"):
        create_mobility_model("levy-flight")
    with pytest.raises(TypeError):
        create_mobility_model("concov", BscapParams())


def test_params_validation() -> None:
    with pytest.raises(ValueError):
        BscapParams(beta=0.0)
    with pytest.raises(ValueError):
        BscapParams(candidate_turns_deg=(-30.0, 0.0, 30.0))
    assert BscapParams(candidate_turns_deg=(-45.0, 0.0, 45.0)).candidate_sector_deltas == (-1, 0, 1)


# --- plain-float fast paths: bitwise the numpy originals ----------------------------------


@pytest.mark.parametrize("k", [0, 1, 3, 7, 8, 9, 16, 25])
def test_degree_and_local_bs_connected_match_the_array_functions(k: int) -> None:
    # One distance matrix for both terms must give weighted_degree's and local_bs_connected's
    # exact values, including numpy's pairwise summation order for 8 or more neighbours.
    gen = rng(k)
    for _ in range(30):
        cand = [(float(e), float(n)) for e, n in gen.uniform(0.0, 6000.0, (5, 2))]
        nbs = []
        for i in range(k):
            pos = (float(gen.uniform(0, 6000)), float(gen.uniform(0, 6000)))
            ce, cn = cand[int(gen.integers(0, 5))]
            # Some planned points exactly 0.6 R, R or a hair past R from a candidate.
            wp = [None, pos, (ce + 600.0, cn), (ce, cn - R), (ce + R + 1e-9, cn)][i % 5]
            hop = None if gen.random() < 0.4 else int(gen.integers(0, 5))
            nbs.append(NeighbourView(i + 1, pos, (0.0, 0.0), 0.0, wp, hop))
        deg, connected = degree_and_local_bs_connected(cand, nbs, BS, R, 0.6)
        want = weighted_degree(cand, [v.planned_position for v in nbs], R, 0.6)
        assert np.array(deg).tobytes() == want.tobytes()
        assert connected == local_bs_connected(cand, nbs, BS, R).tolist()


def test_pick_best_on_lists_and_arrays_draws_alike() -> None:
    values = [0.5, 0.7, 0.7 - 1e-13, 0.2, 0.7]
    allowed = [True, True, True, False, True]
    a, b = rng(3), rng(3)
    got_list = [pick_best(values, allowed, a, maximise=True) for _ in range(20)]
    got_array = [
        pick_best(np.array(values), np.array(allowed), b, maximise=True) for _ in range(20)
    ]
    assert got_list == got_array and set(got_list) == {1, 2, 4}
    assert a.bit_generator.state == b.bit_generator.state
    assert pick_best(values, allowed, rng(), maximise=False) == 0
    with pytest.raises(ValueError, match="no allowed option"):
        pick_best(values, [False] * 5, rng(), maximise=True)
