"""BS-CAP next-waypoint selection (BS-connectivity-aware pheromone mobility).

Per call (the agent core calls every control step), in this order:

1. Collision avoidance: a neighbour predicted within ``avoidance_distance_m`` -> a short
   sidestep waypoint away from it (:mod:`uav_agent.mobility.collision`).
2. Start (no waypoint yet) -> least-pheromone direction of all eight.
3. Within ``edge_margin_m`` of a map edge *and heading out of it* -> least-pheromone of all
   eight. (The authors' code re-plans every step while inside the margin; re-planning only
   while still heading out gives the same first choice without re-drawing ties each step.)
4. Farther than ``acceptance_radius_m`` from the current waypoint -> keep it.
5. Otherwise score the five forward candidates, the centres of the cells two cells away in
   the heading's sector and at -90, -45, +45, +90 degrees:
   ``S = alpha(deg) * (1 - pheromone)``. Take the best BS-connected candidate. If none is
   BS-connected, take the candidate nearest the planned point of the neighbour with the
   lowest hop count (the BS if it is a neighbour); if no neighbour has a route, take the
   best score regardless of connectivity. Off-map candidates are never taken.

"BS-connected" follows ``BscapParams.connectivity`` (see :class:`BsConnectivity`):

* ``oracle``, the BS-CAP authors' published rule: the candidate lies in the BS's component
  of the graph over the BS and every UAV's true next waypoint (this UAV at the candidate).
  Its fallback is the spec's (step 5), on the Hellos' hop counts. The authors' code falls
  back on the true graph of current positions instead; measured here, that keeps a third
  fewer UAVs BS-connected (a UAV whose route just broke drifts off at once, where the
  Hellos' route lingers for a route timeout and steers it back; docs/bscap.md).
* ``distributed``: within R of the BS or of the next waypoint of a neighbour whose planned
  route counts (planned hop counts over announced next waypoints, from Hellos).
* ``gossip``: the published test on the UAV's own picture of every next waypoint, built
  from Hellos and the planned-points shares its neighbours relay (reports of bounded age).
* ``one-hop``: within R of the BS or of the next waypoint of a neighbour with a route now.

Ties are broken with the caller's ``numpy.random.Generator``, which is drawn from only when
there is a tie.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from uav_agent.config.enums import BsConnectivity
from uav_agent.mobility.collision import AvoidanceParams, avoidance_decision
from uav_agent.mobility.connectivity import (
    alpha_weight,
    degree_and_local_bs_connected,
    distributed_bs_connected,
    oracle_degree_and_bs_connected,
)
from uav_agent.mobility.grid import Cell, Grid, Vec2
from uav_agent.mobility.pheromone import BoolGrid, PheromoneMap
from uav_agent.mobility.records import (
    CandidateScore,
    Decision,
    NeighbourView,
    OracleView,
    OwnState,
    PlannedView,
    Reason,
    waypoint_reached,
)
from uav_agent.mobility.sectors import all_sectors, candidate_cell, forward_sectors


@dataclass(frozen=True, slots=True)
class BscapParams:
    """BS-CAP parameters (defaults: the paper and the authors' published code).

    Attributes:
        radio_range_m: R, the unit-disk radio range, metres.
        beta: the alpha-curve knee; deg <= beta ramps alpha from 0 to 1. Paper: 1.5.
        bs_position: the BS, local ``(e, n)`` metres.
        acceptance_radius_m: a new waypoint is chosen within this distance of the
            current one, metres.
        pass_radius_m: a waypoint left behind within this distance also counts as reached
            (a fixed wing cannot always turn tight enough to pass within the acceptance
            radius), metres.
        edge_margin_m: within this distance of a map edge (and heading out) the UAV takes
            the least-pheromone of all eight directions, metres.
        degree_full_weight_fraction: a neighbour's planned point within this fraction of R
            of a candidate counts 1 towards its degree; the weight then falls linearly to 0
            at R (0.6 gives BS-CAP's 2.5 (1 - d / R)).
        candidate_step_cells: candidates lie this many cells away (2).
        candidate_turns_deg: candidate directions relative to the heading's sector,
            clockwise, degrees; multiples of 45 (BS-CAP: -90, -45, 0, 45, 90).
        evaporation: E, pheromone fraction lost per second (used where the map is built).
        diffusion: D, pheromone fraction diffused per second (used where the map is built).
        whole_map_merge: merge neighbours' whole maps (authors' code) instead of the Hello's
            5 x 5 patch (paper). Read by the agent core; selection does not depend on it.
        connectivity: the BS-connectivity rule (``oracle`` needs an :class:`OracleView`).
        planned_range_fraction: the distributed rule counts a candidate within this
            fraction of R of a planned point (a margin for plans up to a Hello old).
        return_to_bs_without_route: with no route at all, steer toward the BS instead of
            taking the best score (the spec's default is the best score).
        avoidance_enabled: do collision avoidance.
        avoidance_distance_m: predicted separation that triggers avoidance, metres.
        avoidance_lookahead_s: prediction horizon for avoidance, seconds.
        avoidance_away_m: avoidance leg away from the neighbour, metres.
        avoidance_forward_m: avoidance leg along the own heading, metres.
        avoidance_push_away: push along the whole away vector (authors' code), not sideways.
        acceptance_lookahead_s: the waypoint also counts as reached when the position this
            far ahead is within ``acceptance_radius_m`` (authors' code: 1 s), seconds.
        tie_tolerance: scores within this of the best count as tied.
    """

    radio_range_m: float = 1000.0
    beta: float = 1.5
    bs_position: Vec2 = (3000.0, 200.0)
    acceptance_radius_m: float = 50.0
    pass_radius_m: float = 250.0
    acceptance_lookahead_s: float = 0.0
    edge_margin_m: float = 40.0
    degree_full_weight_fraction: float = 0.6
    candidate_step_cells: int = 2
    candidate_turns_deg: tuple[float, ...] = (-90.0, -45.0, 0.0, 45.0, 90.0)
    evaporation: float = 0.006
    diffusion: float = 0.006
    whole_map_merge: bool = False
    connectivity: BsConnectivity = BsConnectivity.DISTRIBUTED
    planned_range_fraction: float = 0.92
    return_to_bs_without_route: bool = False
    avoidance_enabled: bool = True
    avoidance_distance_m: float = 280.0
    avoidance_lookahead_s: float = 1.0
    avoidance_away_m: float = 60.0
    avoidance_forward_m: float = 60.0
    avoidance_push_away: bool = False
    tie_tolerance: float = 1e-12

    def __post_init__(self) -> None:
        if self.radio_range_m <= 0 or self.beta <= 0:
            raise ValueError("BscapParams: radio_range_m and beta must be positive")
        if self.candidate_step_cells < 1:
            raise ValueError("BscapParams: candidate_step_cells must be >= 1")
        if not 0 < self.planned_range_fraction <= 1:
            raise ValueError("BscapParams: planned_range_fraction must lie in (0, 1]")
        if not 0.0 < self.degree_full_weight_fraction < 1.0:
            raise ValueError("BscapParams: degree_full_weight_fraction must lie in (0, 1)")
        if not self.candidate_turns_deg or any(t % 45.0 != 0.0 for t in self.candidate_turns_deg):
            raise ValueError("BscapParams: candidate_turns_deg must be multiples of 45")

    @property
    def oracle_connectivity(self) -> bool:
        """Whether the rule is the oracle (the engine then hands out an OracleView)."""
        return self.connectivity is BsConnectivity.ORACLE

    @property
    def candidate_sector_deltas(self) -> tuple[int, ...]:
        """``candidate_turns_deg`` as sector offsets (45 degrees each)."""
        return tuple(round(t / 45.0) for t in self.candidate_turns_deg)

    @property
    def avoidance(self) -> AvoidanceParams:
        """The collision-avoidance parameters."""
        return AvoidanceParams(
            enabled=self.avoidance_enabled,
            distance_m=self.avoidance_distance_m,
            lookahead_s=self.avoidance_lookahead_s,
            away_m=self.avoidance_away_m,
            forward_m=self.avoidance_forward_m,
            push_away=self.avoidance_push_away,
        )


def pick_best(
    values: Sequence[float] | NDArray[np.float64],
    allowed: Sequence[bool] | NDArray[np.bool_],
    rng: np.random.Generator,
    *,
    maximise: bool,
    tolerance: float = 1e-12,
) -> int:
    """Index of the best allowed value; ties (within ``tolerance``) drawn from ``rng``.

    Plain Python over the handful of candidates (numpy's per-call overhead dwarfs the work
    here); the comparisons are numpy's ``v >= v.max() - tolerance`` on the same floats.
    Raises ValueError if nothing is allowed.
    """
    idx = [k for k, ok in enumerate(allowed) if ok]
    if not idx:
        raise ValueError("pick_best: no allowed option")
    v = [values[k] if maximise else -values[k] for k in idx]
    top = max(v) - tolerance
    ties = [k for k, x in zip(idx, v, strict=True) if x >= top]
    if len(ties) == 1:
        return ties[0]
    return ties[int(rng.integers(len(ties)))]


def heading_out_near_edge(own: OwnState, grid: Grid, margin_m: float) -> bool:
    """True if the UAV is within ``margin_m`` of an edge (or outside) and heading out of it."""
    e, n = own.position
    de, dn = math.sin(own.heading_rad), math.cos(own.heading_rad)
    return (
        (e < margin_m and de < 0)
        or (grid.width_m - e < margin_m and de > 0)
        or (n < margin_m and dn < 0)
        or (grid.height_m - n < margin_m and dn > 0)
    )


def least_pheromone_direction(
    cell: Cell,
    pheromone: PheromoneMap,
    rng: np.random.Generator,
    reason: Reason,
    *,
    step: int = 2,
    mask: BoolGrid | None = None,
    tolerance: float = 1e-12,
) -> Decision:
    """Start/edge rule: of all eight directions, the on-map candidate with least pheromone."""
    grid = pheromone.grid
    nx, ny = grid.nx, grid.ny
    sectors = all_sectors()
    cells = [candidate_cell(cell, s, step) for s in sectors]
    in_map = [0 <= ix < nx and 0 <= iy < ny for ix, iy in cells]  # grid.cell_in_map
    p = pheromone.smoothed_at(cells, mask)
    records = tuple(
        CandidateScore(
            sector=s,
            cell=c,
            point=grid.cell_centre(*c),
            in_map=ok,
            pheromone=pk,
            score=1.0 - pk,
        )
        for s, c, ok, pk in zip(sectors, cells, in_map, p, strict=True)
    )
    if not any(in_map):  # only on a map under 3 cells across: stay at the own cell
        return Decision(waypoint=grid.cell_centre(*cell), reason=reason, candidates=records)
    k = pick_best(p, in_map, rng, maximise=False, tolerance=tolerance)
    return Decision(waypoint=records[k].point, reason=reason, candidates=records, chosen=k)


def select_waypoint(
    now: float,
    own: OwnState,
    neighbours: Sequence[NeighbourView],
    pheromone: PheromoneMap,
    rng: np.random.Generator,
    params: BscapParams,
    *,
    mask: BoolGrid | None = None,
    oracle: OracleView | None = None,
    planned: PlannedView | None = None,
) -> Decision:
    """One BS-CAP decision (see the module docstring for the rule order).

    Args:
        now: current time, seconds (used to dead-reckon neighbours for avoidance).
        own: the deciding UAV.
        neighbours: live neighbours from Hellos (an entry with ``own.node_id`` is ignored).
        pheromone: the UAV's own map.
        rng: the UAV's seeded generator, for ties.
        params: the parameters.
        mask: TC-Pipe mask (True = pheromone treated as 0 for scoring), or None.
        oracle: every UAV's true next waypoint; required by the oracle rule.
        planned: the UAV's own picture of the next waypoints; required by the gossip rule.
    """
    return _select_waypoint(
        now, own, neighbours, pheromone, rng, params, params.avoidance, mask, oracle, planned
    )


def _select_waypoint(
    now: float,
    own: OwnState,
    neighbours: Sequence[NeighbourView],
    pheromone: PheromoneMap,
    rng: np.random.Generator,
    params: BscapParams,
    avoidance: AvoidanceParams,
    mask: BoolGrid | None,
    oracle: OracleView | None,
    planned: PlannedView | None,
) -> Decision:
    """:func:`select_waypoint` with ``params.avoidance`` passed in (a model keeps it)."""
    if params.oracle_connectivity and oracle is None:
        raise ValueError("select_waypoint: oracle_connectivity needs an OracleView")
    others, avoid = avoidance_decision(now, own, neighbours, avoidance)
    if avoid is not None:
        return avoid

    grid = pheromone.grid
    step, tol = params.candidate_step_cells, params.tie_tolerance
    if own.waypoint is None:
        return least_pheromone_direction(
            _own_cell(grid, own), pheromone, rng, Reason.START, step=step, mask=mask, tolerance=tol
        )
    if heading_out_near_edge(own, grid, params.edge_margin_m):
        return least_pheromone_direction(
            _own_cell(grid, own), pheromone, rng, Reason.EDGE, step=step, mask=mask, tolerance=tol
        )
    wp = own.waypoint
    if not waypoint_reached(
        own, wp, params.acceptance_radius_m, params.pass_radius_m, params.acceptance_lookahead_s
    ):
        return Decision(wp, Reason.KEEP)
    return choose_forward_candidate(
        own,
        _own_cell(grid, own),
        others,
        pheromone,
        rng,
        params,
        mask=mask,
        oracle=oracle,
        planned=planned,
    )


def _own_cell(grid: Grid, own: OwnState) -> Cell:
    """The cell the candidates are taken from (worked out only by the rules that score)."""
    return grid.clamp_cell(*grid.cell_of(*own.position))


def choose_forward_candidate(
    own: OwnState,
    cell: Cell,
    others: Sequence[NeighbourView],
    pheromone: PheromoneMap,
    rng: np.random.Generator,
    params: BscapParams,
    *,
    mask: BoolGrid | None = None,
    oracle: OracleView | None = None,
    planned: PlannedView | None = None,
) -> Decision:
    """Score the five forward candidates from ``cell`` and pick one (step 5 of the rules).

    The per-candidate arithmetic is on plain floats (five of them: numpy's per-call cost
    would dominate); each value is the same IEEE operation on the same operands as the
    element-wise numpy expression it stands for, so the scores are bitwise the same.
    """
    grid = pheromone.grid
    nx, ny = grid.nx, grid.ny
    tol = params.tie_tolerance
    sectors = forward_sectors(own.heading_rad, params.candidate_sector_deltas)
    cells = [candidate_cell(cell, s, params.candidate_step_cells) for s in sectors]
    in_map = [0 <= ix < nx and 0 <= iy < ny for ix, iy in cells]  # grid.cell_in_map
    if not any(in_map):
        return least_pheromone_direction(
            cell,
            pheromone,
            rng,
            Reason.NO_FORWARD_CANDIDATE,
            step=params.candidate_step_cells,
            mask=mask,
            tolerance=tol,
        )
    points = [grid.cell_centre(*c) for c in cells]
    p = pheromone.smoothed_at(cells, mask)
    rule = params.connectivity
    connected: list[bool]
    if rule is BsConnectivity.ORACLE or rule is BsConnectivity.GOSSIP:
        view: OracleView | PlannedView | None = oracle if rule is BsConnectivity.ORACLE else planned
        if view is None:
            raise ValueError(f"choose_forward_candidate: the {rule} rule needs its view")
        # The published rule reads every UAV's next waypoint and the BS, from everybody's
        # last Hello (the authors' channel is global): degree on the same global view. The
        # gossip rule asks the same of what the UAV has heard.
        deg, connected = oracle_degree_and_bs_connected(
            points,
            own.node_id,
            view,
            params.bs_position,
            params.radio_range_m,
            params.degree_full_weight_fraction,
        )
    else:
        deg, local = degree_and_local_bs_connected(
            points,
            others,
            params.bs_position,
            params.radio_range_m,
            params.degree_full_weight_fraction,
        )
        if rule is BsConnectivity.DISTRIBUTED:
            connected = distributed_bs_connected(
                points,
                others,
                params.bs_position,
                params.radio_range_m,
                params.planned_range_fraction,
            ).tolist()
        else:
            connected = local
    alpha = [alpha_weight(d, params.beta) for d in deg]
    score = [a * (1.0 - pk) for a, pk in zip(alpha, p, strict=True)]  # alpha * (1 - p)
    records = tuple(
        CandidateScore(
            sector=s,
            cell=c,
            point=pt,
            in_map=ok,
            pheromone=pk,
            degree=dk,
            alpha=ak,
            score=sk,
            bs_connected=ck,
        )
        for s, c, pt, ok, pk, dk, ak, sk, ck in zip(
            sectors, cells, points, in_map, p, deg, alpha, score, connected, strict=True
        )
    )

    usable = [ok and ck for ok, ck in zip(in_map, connected, strict=True)]
    if any(usable):
        k = pick_best(score, usable, rng, maximise=True, tolerance=tol)
        return Decision(records[k].point, Reason.BEST_CONNECTED, records, chosen=k)

    routed = [nb for nb in others if nb.hop_count is not None]
    if routed:
        best = min(routed, key=lambda nb: (nb.hop_count, nb.node_id))
        k = _nearest(points, best.planned_position, in_map, rng, tol)
        return Decision(records[k].point, Reason.STEER_TO_ROUTE, records, chosen=k)
    if params.return_to_bs_without_route:
        k = _nearest(points, params.bs_position, in_map, rng, tol)
        return Decision(records[k].point, Reason.STEER_TO_BS, records, chosen=k)
    k = pick_best(score, in_map, rng, maximise=True, tolerance=tol)
    return Decision(records[k].point, Reason.NO_ROUTE_BEST, records, chosen=k)


def _nearest(
    points: Sequence[Vec2],
    target: Vec2,
    allowed: Sequence[bool],
    rng: np.random.Generator,
    tolerance: float,
) -> int:
    d = [math.hypot(p[0] - target[0], p[1] - target[1]) for p in points]
    return pick_best(d, allowed, rng, maximise=False, tolerance=tolerance)


class BscapModel:
    """BS-CAP as a :class:`uav_agent.mobility.registry.MobilityModel`."""

    __slots__ = ("_avoidance", "_avoidance_of", "params")

    def __init__(self, params: BscapParams | None = None) -> None:
        self.params = params if params is not None else BscapParams()
        # params.avoidance builds a new dataclass per call: kept here, for the params it
        # came from (``params`` is a public attribute, so a replacement is followed).
        self._avoidance_of = self.params
        self._avoidance = self.params.avoidance

    @property
    def name(self) -> str:
        return "bs-cap"

    def next_waypoint(
        self,
        now: float,
        own: OwnState,
        neighbours: Sequence[NeighbourView],
        pheromone: PheromoneMap,
        rng: np.random.Generator,
        *,
        mask: BoolGrid | None = None,
        oracle: OracleView | None = None,
        planned: PlannedView | None = None,
    ) -> Decision:
        params = self.params
        if params is not self._avoidance_of:
            self._avoidance_of, self._avoidance = params, params.avoidance
        return _select_waypoint(
            now, own, neighbours, pheromone, rng, params, self._avoidance, mask, oracle, planned
        )
