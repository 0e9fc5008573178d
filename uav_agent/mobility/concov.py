"""ConCov mobility: a flocking / potential-field model that trades coverage for BS connectivity.

The original ConCov is not public; the paper describes it as "a modified flocking behavior
... artificial potential fields, along with 1-hop neighbor locations and their routing
information, to minimize overlap in the area sensed by neighboring UAVs but maintain BS
connectivity". The model here follows the revised spec (algorithms.md, "ConCov mobility"):
three terms, every one computed from what the UAV itself knows (its own telemetry, its own
pheromone map, its neighbours' last Hellos)::

    F = (1 - omega) * (E + S) + omega * C

* **Exploration** ``E`` (unit length, or zero): of ``explore_directions`` compass directions
  evenly spaced from north, the one whose ray looks least visited, with a bias toward the
  current heading so that the UAV keeps a line instead of dithering. A ray's *novelty* is
  the mean of ``1 - P`` over the UAV's own pheromone map (its trail and the patches merged
  from Hellos) at the cells ``explore_ranges_m`` along it; off-map points count as visited
  (``P = 1``). Score ``novelty + explore_persistence * cos(direction - heading)``; exact ties
  are drawn from the UAV's generator. ``E`` is zero when no ray has any novelty.
* **Separation** ``S``: from each 1-hop neighbour (the BS included) closer than
  ``separation_m``, the sensing-overlap distance, a push along the line from it to the UAV
  of ``separation_gain * (1 - d / separation_m)``; the map edges push inward the same way
  within ``edge_range_m`` (``edge_gain * (1 - d / edge_range_m)``).
* **Cohesion** ``C``: toward the *parent*, the nearest of the neighbours announcing the
  lowest hop count to the BS, only while the link to it nears the range limit:
  ``cohesion_gain * max(ramp_d, ramp_llt)`` with ``ramp_d`` rising linearly from 0 at
  ``cohesion_on_fraction * R`` to 1 at R, and ``ramp_llt = 1 - LLT / cohesion_llt_s`` (the
  link's predicted lifetime, the standard link-expiration formula) when that is positive.
  Below the threshold and with a long-lived link, cohesion is exactly off. A UAV with no
  routed neighbour has no cohesion: it explores on its own (which is what makes ConCov less
  connected than BS-CAP).

Neighbours are dead-reckoned to ``now`` from their last Hello; a neighbour that announces a
loiter circle (a target UAV or a relay) is taken at the circle's centre. ``omega`` (paper:
0.5) weighs cohesion against exploration plus separation.

Calibration (docs/routing.md, "ConCov mobility", has the runs): with ``cohesion_gain = 1``
cohesion only *equals* a unit exploration pull at the range limit, so a UAV exploring
straight away from its parent stalls near R and sweeps sideways, but any separation push
from behind carries it over the limit: the link is leaky, the swarm splits into a few
components and covers about as fast as BS-CAP, less connected than its oracle rule. At
``cohesion_gain = 1.25`` the swarm already holds together (88 % BS-connected, coverage
13 points behind at 1000 s), and at 2 with a 10 s lifetime term it stays one blob (100 %,
coverage stuck at 50 %). The 5 s lifetime term adds nothing at 20 m/s (the distance ramp is
larger unless the pair separates faster than 40 m/s) and reacts earlier at 40 m/s.

The waypoint is ``lookahead_m`` ahead along ``F`` (clamped onto the map), recomputed on every
call: a continuous field, not waypoint to waypoint. With no force at all the UAV holds its
heading. Collision avoidance (shared with BS-CAP) runs first.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from uav_agent.mobility.collision import AvoidanceParams, avoidance_decision
from uav_agent.mobility.grid import Grid, Vec2
from uav_agent.mobility.link_lifetime import link_lifetime
from uav_agent.mobility.pheromone import BoolGrid, PheromoneMap
from uav_agent.mobility.records import (
    Decision,
    NeighbourView,
    OracleView,
    OwnState,
    PlannedView,
    Reason,
)

__all__ = [
    "ConcovModel",
    "ConcovParams",
    "ConcovTerms",
    "cohesion_force",
    "concov_terms",
    "direction_novelty",
    "exploration_force",
    "link_lifetime",
    "parent_of",
    "separation_force",
]

LLT_CAP_S = 300.0
"""Lifetime of a link whose ends move (almost) together: long, but finite."""


@dataclass(frozen=True, slots=True)
class ConcovParams:
    """ConCov parameters (see the module docstring for the model).

    Attributes:
        radio_range_m: R, metres.
        omega: weight of cohesion against exploration + separation (paper: 0.5).
        explore_directions: number of compass directions the exploration term compares.
        explore_ranges_m: distances along each direction at which the pheromone is read,
            metres.
        explore_persistence: bonus ``* cos(direction - heading)`` added to a direction's
            novelty (in [0, 1]), so that the UAV holds its line over uniform ground.
        separation_m: sensing-overlap distance: neighbours closer than this repel, metres.
        separation_gain: push of a neighbour at distance 0 (falls linearly to 0).
        edge_range_m: the map edges repel within this distance, metres.
        edge_gain: push of an edge at distance 0 (falls linearly to 0).
        cohesion_on_fraction: cohesion starts when the parent is this fraction of R away.
        cohesion_llt_s: cohesion also acts when the parent link's predicted lifetime is
            below this, seconds (0: distance only).
        cohesion_gain: cohesion at the range limit (or at a link lifetime of 0).
        lookahead_m: distance of the waypoint ahead along the resultant, metres.
        min_force: below this resultant magnitude no force is taken to act.
        avoidance_enabled, avoidance_distance_m, avoidance_lookahead_s, avoidance_away_m,
        avoidance_forward_m: collision avoidance, as in :class:`BscapParams`.
    """

    radio_range_m: float = 1000.0
    omega: float = 0.5
    explore_directions: int = 16
    explore_ranges_m: tuple[float, ...] = (200.0, 400.0, 600.0)
    explore_persistence: float = 0.2
    separation_m: float = 400.0
    separation_gain: float = 1.0
    edge_range_m: float = 200.0
    edge_gain: float = 2.0
    cohesion_on_fraction: float = 0.8
    cohesion_llt_s: float = 5.0
    cohesion_gain: float = 1.0
    lookahead_m: float = 200.0
    min_force: float = 1e-6
    avoidance_enabled: bool = True
    avoidance_distance_m: float = 280.0
    avoidance_lookahead_s: float = 1.0
    avoidance_away_m: float = 60.0
    avoidance_forward_m: float = 60.0
    avoidance_push_away: bool = False

    def __post_init__(self) -> None:
        if not 0.0 <= self.omega <= 1.0:
            raise ValueError("ConcovParams: omega must lie in [0, 1]")
        if self.radio_range_m <= 0 or self.lookahead_m <= 0:
            raise ValueError("ConcovParams: radio_range_m and lookahead_m must be positive")
        if self.separation_m <= 0 or self.edge_range_m <= 0:
            raise ValueError("ConcovParams: separation_m and edge_range_m must be positive")
        if self.explore_directions < 1 or not self.explore_ranges_m:
            raise ValueError("ConcovParams: need at least one direction and one range")
        if any(r <= 0 for r in self.explore_ranges_m):
            raise ValueError("ConcovParams: explore_ranges_m must be positive")
        if not 0.0 < self.cohesion_on_fraction < 1.0:
            raise ValueError("ConcovParams: cohesion_on_fraction must lie in (0, 1)")
        if min(self.separation_gain, self.edge_gain, self.cohesion_gain) < 0:
            raise ValueError("ConcovParams: gains must be >= 0")
        if self.cohesion_llt_s < 0 or self.explore_persistence < 0:
            raise ValueError("ConcovParams: cohesion_llt_s and explore_persistence must be >= 0")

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


@dataclass(frozen=True, slots=True)
class ConcovTerms:
    """The three terms of one decision and their weighted sum (forces in ``(e, n)``).

    Attributes:
        exploration: ``E``, unit length or zero.
        separation: ``S``, neighbours and edges.
        cohesion: ``C``, zero below the threshold.
        parent: id of the neighbour cohesion points at (None: no routed neighbour).
        omega: the weight of cohesion in :attr:`resultant`.
    """

    exploration: Vec2
    separation: Vec2
    cohesion: Vec2
    parent: int | None
    omega: float

    @property
    def resultant(self) -> Vec2:
        """``(1 - omega) * (E + S) + omega * C``."""
        w = self.omega
        e, s, c = self.exploration, self.separation, self.cohesion
        return ((1.0 - w) * (e[0] + s[0]) + w * c[0], (1.0 - w) * (e[1] + s[1]) + w * c[1])


# --- exploration ----------------------------------------------------------------------------


@lru_cache(maxsize=16)
def _fan(n_dirs: int, ranges: tuple[float, ...]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Unit vectors of ``n_dirs`` compass directions from north, clockwise, shape (n, 2), and
    the sample offsets along them, shape (n, len(ranges), 2), metres."""
    az = 2.0 * math.pi * np.arange(n_dirs, dtype=np.float64) / n_dirs
    units = np.stack([np.sin(az), np.cos(az)], axis=1)
    offsets = units[:, None, :] * np.asarray(ranges, dtype=np.float64)[None, :, None]
    units.flags.writeable = False
    offsets.flags.writeable = False
    return units, offsets


def direction_novelty(
    me: Vec2, pheromone: PheromoneMap, params: ConcovParams
) -> NDArray[np.float64]:
    """Per exploration direction, the mean of ``1 - P`` at its sample points (off map: 0)."""
    grid = pheromone.grid
    _, offsets = _fan(params.explore_directions, params.explore_ranges_m)
    pts = offsets + np.asarray(me, dtype=np.float64)
    ix = np.floor(pts[..., 0] / grid.cell_m).astype(np.intp)
    iy = np.floor(pts[..., 1] / grid.cell_m).astype(np.intp)
    on = (ix >= 0) & (ix < grid.nx) & (iy >= 0) & (iy < grid.ny)
    values = pheromone.values
    p = np.ones(ix.shape, dtype=np.float64)
    p[on] = values[iy[on], ix[on]]
    novelty: NDArray[np.float64] = (1.0 - np.clip(p, 0.0, 1.0)).mean(axis=1)
    return novelty


def exploration_force(
    own: OwnState, pheromone: PheromoneMap, params: ConcovParams, rng: np.random.Generator
) -> Vec2:
    """``E``: the unit vector of the least-visited direction (heading-biased), or zero when
    every direction looks fully visited."""
    novelty = direction_novelty(own.position, pheromone, params)
    if float(novelty.max()) <= 0.0:
        return (0.0, 0.0)
    units, _ = _fan(params.explore_directions, params.explore_ranges_m)
    heading = (math.sin(own.heading_rad), math.cos(own.heading_rad))
    score = novelty + params.explore_persistence * (units @ np.asarray(heading))
    top = float(score.max()) - 1e-12
    ties = np.flatnonzero(score >= top)
    k = int(ties[0]) if len(ties) == 1 else int(ties[int(rng.integers(len(ties)))])
    return (float(units[k, 0]), float(units[k, 1]))


# --- separation -----------------------------------------------------------------------------


def separation_force(me: Vec2, others: Sequence[Vec2], grid: Grid, params: ConcovParams) -> Vec2:
    """``S``: ``separation_gain * (1 - d / separation_m)`` away from each neighbour closer
    than ``separation_m`` (coincident ones add 0), plus the inward push of near edges."""
    fe, fn = 0.0, 0.0
    reach = params.separation_m
    # A UAV has a handful of neighbours (degree about 3): a plain loop beats building arrays.
    for q in others:
        de, dn = me[0] - q[0], me[1] - q[1]
        d = math.hypot(de, dn)
        if 0.0 < d < reach:
            k = params.separation_gain * (1.0 - d / reach) / d
            fe += k * de
            fn += k * dn

    def push(d: float) -> float:
        if d >= params.edge_range_m:
            return 0.0
        return params.edge_gain * (1.0 - d / params.edge_range_m)

    e, n = me
    fe += push(e) - push(grid.width_m - e)
    fn += push(n) - push(grid.height_m - n)
    return (fe, fn)


# --- cohesion -------------------------------------------------------------------------------


def _where(nb: NeighbourView, now: float) -> Vec2:
    """Where a neighbour is taken to be: its loiter centre, else dead-reckoned to ``now``."""
    centre = nb.loiter_centre
    return centre if centre is not None else nb.predicted_position(now)


def _velocity(nb: NeighbourView) -> Vec2:
    return (0.0, 0.0) if nb.loiter_centre is not None else nb.velocity


def parent_of(
    now: float, own: OwnState, neighbours: Sequence[NeighbourView]
) -> NeighbourView | None:
    """The nearest of the neighbours announcing the lowest hop count (ties: lowest id)."""
    best: tuple[int, float, int] | None = None
    parent: NeighbourView | None = None
    me = own.position
    for nb in neighbours:
        if nb.hop_count is None or nb.node_id == own.node_id:
            continue
        q = _where(nb, now)
        key = (nb.hop_count, math.hypot(q[0] - me[0], q[1] - me[1]), nb.node_id)
        if best is None or key < best:
            best, parent = key, nb
    return parent


def cohesion_force(
    now: float, own: OwnState, parent: NeighbourView | None, params: ConcovParams
) -> Vec2:
    """``C``: toward ``parent``, ``cohesion_gain * max(ramp_d, ramp_llt)`` (see the module
    docstring); zero while the link is short of the threshold and long-lived."""
    if parent is None:
        return (0.0, 0.0)
    me = own.position
    q = _where(parent, now)
    de, dn = q[0] - me[0], q[1] - me[1]
    d = math.hypot(de, dn)
    if d <= 0.0:
        return (0.0, 0.0)
    r = params.radio_range_m
    r_on = params.cohesion_on_fraction * r
    ramp = min(max((d - r_on) / (r - r_on), 0.0), 1.0)
    if params.cohesion_llt_s > 0.0:
        llt = link_lifetime(me, own.velocity, q, _velocity(parent), r, LLT_CAP_S)
        ramp = max(ramp, 1.0 - llt / params.cohesion_llt_s)
    if ramp <= 0.0:
        return (0.0, 0.0)
    k = params.cohesion_gain * ramp / d
    return (k * de, k * dn)


# --- the model ------------------------------------------------------------------------------


def concov_terms(
    now: float,
    own: OwnState,
    neighbours: Sequence[NeighbourView],
    pheromone: PheromoneMap,
    params: ConcovParams,
    rng: np.random.Generator,
) -> ConcovTerms:
    """The three ConCov terms at the UAV (an entry with ``own.node_id`` is ignored)."""
    others = [nb for nb in neighbours if nb.node_id != own.node_id]
    explore = exploration_force(own, pheromone, params, rng)
    sep = separation_force(own.position, [_where(nb, now) for nb in others], pheromone.grid, params)
    parent = parent_of(now, own, others)
    coh = cohesion_force(now, own, parent, params)
    return ConcovTerms(explore, sep, coh, None if parent is None else parent.node_id, params.omega)


class ConcovModel:
    """ConCov as a :class:`uav_agent.mobility.registry.MobilityModel` (ignores the TC-Pipe
    mask and the oracle: ConCov knows only its own map and its Hellos)."""

    __slots__ = ("params",)

    def __init__(self, params: ConcovParams | None = None) -> None:
        self.params = params if params is not None else ConcovParams()

    @property
    def name(self) -> str:
        return "concov"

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
        p = self.params
        others, avoid = avoidance_decision(now, own, neighbours, p.avoidance)
        if avoid is not None:
            return avoid
        fx, fy = concov_terms(now, own, others, pheromone, p, rng).resultant
        mag = math.hypot(fx, fy)
        if mag < p.min_force:
            ux, uy = math.sin(own.heading_rad), math.cos(own.heading_rad)
            reason = Reason.HOLD_HEADING
        else:
            ux, uy = fx / mag, fy / mag
            reason = Reason.POTENTIAL_FIELD
        grid = pheromone.grid
        half = 0.5 * grid.cell_m
        # A waypoint off the map would make the UAV scan nothing on its way there.
        e = min(max(own.position[0] + p.lookahead_m * ux, half), grid.width_m - half)
        n = min(max(own.position[1] + p.lookahead_m * uy, half), grid.height_m - half)
        return Decision((e, n), reason)
