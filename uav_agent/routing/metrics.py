"""Route metrics of Pipe routing: link lifetime, route metrics, admission, cost, selection.

Pure functions on plain values (no clock, no I/O). Units: metres, seconds, m/s, battery
percent. Equation numbers are those of the paper's Pipe routing section
(``paper-excerpt.tex``, "Description of Routing Metrics" and "Active Route Selection"):

* eq. 1, route energy: ``En_R = min_{i in N_R} En_i`` (:func:`route_metrics`);
* eq. 2, lifetime condition: ``RLT_R > TTL`` (:func:`meets_lifetime`);
* eq. 3, energy condition: ``En_R > En_th + delta_e`` (:func:`meets_energy`);
* eq. 4, cost: ``C_R = w1 (HC_R / HC_min) + w2 (IL_R / (IL_min + alpha IL_R))``
  (:func:`route_cost`), where ``(.)_min`` is the minimum over the set X of known routes that
  satisfy eqs. 2 and 3; only routes with ``HC_R <= HC_min + 3`` are considered.

Link lifetime is the standard link-expiration formula (``algorithms.md``, "Link lifetime,
route metrics"), 2-D, on straight-line extrapolation of the current velocities
(:func:`link_lifetime`). A loitering UAV (a target UAV, a relay, a UAV circling the BS)
announces its circle, and a link with a loitering end is predicted along the circle
(:func:`llt_with_loiter`, :func:`predict_motion`): a straight line from a circling UAV
leaves the circle within seconds, and refused links to target UAVs that never left range.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

# Re-exported: routing's callers take the formula from here, as before it moved below.
from uav_agent.mobility.link_lifetime import REL_SPEED_SQ_EPS as REL_SPEED_SQ_EPS
from uav_agent.mobility.link_lifetime import link_lifetime as link_lifetime
from uav_agent.routing.k_paths import shortest_simple_paths

if TYPE_CHECKING:
    import networkx as nx

Vec2 = tuple[float, float]
"""A 2-D vector ``(x, y)``: a position in metres or a velocity in m/s."""

NodeId = int
Path = tuple[NodeId, ...]

# --- loitering ends -----------------------------------------------------------------------

#: A node flying its announced loiter circle: its distance from the centre is within this
#: fraction of the announced radius (the autopilot's capture band; a UAV still flying to its
#: circle is farther out and is predicted on a straight line, which is where it heads).
LOITER_RADIUS_TOLERANCE = 0.5
#: ... and its velocity is mostly tangential: the radial part is at most this share of its
#: speed (a UAV crossing the circle to reach it is not circling yet).
LOITER_MAX_RADIAL_SHARE = 0.5
#: Sampling step of the distance along circular motion, seconds: at most this, and at most
#: 1/32 of a lap. An excursion out of range shorter than a step can go unseen; it would cost
#: less than one MAC frame's retries.
LOITER_STEP_S = 0.25
LOITER_STEPS_PER_LAP = 32
#: Bisections that refine the first sampled exit (0.25 s / 2^14: 15 microseconds, far below
#: anything a Hello period's prediction can tell; each costs two position evaluations).
LOITER_BISECTIONS = 14


@dataclass(frozen=True, slots=True)
class LoiterCircle:
    """Circular motion at constant speed: where a loitering node is predicted to fly.

    Attributes:
        centre: the announced circle's centre ``(x, y)``, metres.
        radius: the node's distance from it now, metres (the circle through its position:
            the prediction starts where the node is; the autopilot keeps it within
            :data:`LOITER_RADIUS_TOLERANCE` of the announced radius).
        omega: angular rate, rad/s; positive is counter-clockwise. ``|omega| = speed / radius``.
        phase: the node's bearing from the centre now, radians (``atan2(dy, dx)``).
    """

    centre: Vec2
    radius: float
    omega: float
    phase: float

    def position(self, t: float) -> Vec2:
        a = self.phase + self.omega * t
        return (
            self.centre[0] + self.radius * math.cos(a),
            self.centre[1] + self.radius * math.sin(a),
        )

    def velocity(self, t: float) -> Vec2:
        a = self.phase + self.omega * t
        s = self.omega * self.radius
        return (-s * math.sin(a), s * math.cos(a))

    def positions(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        a = self.phase + self.omega * t
        return self.centre[0] + self.radius * np.cos(a), self.centre[1] + self.radius * np.sin(a)

    @property
    def lap_s(self) -> float:
        return 2.0 * math.pi / abs(self.omega)


def loiter_circle(
    position: Vec2, velocity: Vec2, centre: Vec2 | None, loiter_radius: float
) -> LoiterCircle | None:
    """The circle a node announcing ``(centre, loiter_radius)`` is predicted on, or None to
    predict it on a straight line: not loitering (``centre`` None or radius <= 0), not moving,
    not on its circle (see :data:`LOITER_RADIUS_TOLERANCE`, :data:`LOITER_MAX_RADIAL_SHARE`),
    or a non-finite input. The sense of rotation is that of its velocity about the centre."""
    if centre is None or not loiter_radius > 0.0:
        return None
    values = (*position, *velocity, *centre, loiter_radius)
    if not all(math.isfinite(x) for x in values):
        return None
    rx, ry = position[0] - centre[0], position[1] - centre[1]
    dist = math.hypot(rx, ry)
    speed = math.hypot(velocity[0], velocity[1])
    if speed * speed <= REL_SPEED_SQ_EPS:
        return None
    if abs(dist - loiter_radius) > LOITER_RADIUS_TOLERANCE * loiter_radius:
        return None
    radial = (rx * velocity[0] + ry * velocity[1]) / dist
    if abs(radial) > LOITER_MAX_RADIAL_SHARE * speed:
        return None
    ccw = rx * velocity[1] - ry * velocity[0] >= 0.0
    omega = speed / dist if ccw else -speed / dist
    return LoiterCircle(centre, dist, omega, math.atan2(ry, rx))


def predict_motion(
    position: Vec2, velocity: Vec2, centre: Vec2 | None, loiter_radius: float, dt: float
) -> tuple[Vec2, Vec2]:
    """Position and velocity ``dt`` seconds on: along the node's loiter circle if it flies one
    (:func:`loiter_circle`), else on a straight line at constant velocity."""
    circle = loiter_circle(position, velocity, centre, loiter_radius)
    if circle is None:
        return (position[0] + velocity[0] * dt, position[1] + velocity[1] * dt), velocity
    return circle.position(dt), circle.velocity(dt)


def velocity_at(
    position: Vec2, velocity: Vec2, centre: Vec2 | None, loiter_radius: float, at: Vec2
) -> Vec2:
    """The velocity of a node seen at ``position`` with ``velocity`` once it is at ``at``:
    on its loiter circle, its speed along the tangent at ``at`` in the same sense of
    rotation; otherwise (or if ``at`` is off the circle) ``velocity`` unchanged."""
    circle = loiter_circle(position, velocity, centre, loiter_radius)
    if circle is None:
        return velocity
    rx, ry = at[0] - circle.centre[0], at[1] - circle.centre[1]
    dist = math.hypot(rx, ry)
    if not dist > 0.0 or abs(dist - loiter_radius) > LOITER_RADIUS_TOLERANCE * loiter_radius:
        return velocity
    speed = math.hypot(velocity[0], velocity[1])
    k = speed / dist if circle.omega > 0 else -speed / dist
    return (-ry * k, rx * k)


def _sure_exit_s(circle: LoiterCircle, p: Vec2, v: Vec2, radius: float, cap: float) -> float:
    """By this time a straight-line node is surely out of range of the circling one: it has
    left the disc of radius ``radius + circle.radius`` about the centre (``cap`` if never)."""
    return link_lifetime(circle.centre, (0.0, 0.0), p, v, radius + circle.radius, cap)


def _sure_stay_s(circle: LoiterCircle, p: Vec2, v: Vec2, radius: float, cap: float) -> float:
    """Until this time a straight-line node is surely in range of the circling one: it is
    within ``radius - circle.radius`` of the centre (0 if it is not now)."""
    inner = radius - circle.radius
    if inner <= 0.0:
        return 0.0
    return link_lifetime(circle.centre, (0.0, 0.0), p, v, inner, cap)


def llt_with_loiter(
    p_i: Vec2,
    v_i: Vec2,
    p_j: Vec2,
    v_j: Vec2,
    radius: float,
    cap: float = 300.0,
    *,
    centre_i: Vec2 | None = None,
    loiter_radius_i: float = 0.0,
    centre_j: Vec2 | None = None,
    loiter_radius_j: float = 0.0,
) -> float:
    """Link lifetime, seconds, with loitering ends predicted along their circles.

    Each end announces a loiter circle ``(centre, loiter_radius)`` or none (``centre``
    None). An end on its circle (:func:`loiter_circle`) moves along it at its current speed,
    in its current sense of rotation; any other end moves on a straight line. With no end on
    a circle this is :func:`link_lifetime` exactly. Otherwise the LLT is the first time the
    distance exceeds ``radius``: the distance is sampled every :data:`LOITER_STEP_S` (at most
    1/32 of a lap) between two bounds and the first sampled exit is refined by bisection:

    * lower bound: a straight-line end within ``radius - r`` of a circle's centre (``r``
      the circle's radius) is in range whatever the phase; two circles with
      ``|c_i - c_j| + r_i + r_j <= radius`` are in range for ever (``cap``);
    * upper bound: a straight-line end farther than ``radius + r`` from the centre is out of
      range whatever the phase; no exit found by then returns that time (``cap`` at most).

    Like :func:`link_lifetime`: ends farther apart than ``radius`` give 0, the result lies in
    ``[0, cap]``, and the value is symmetric in i and j.

    Raises:
        ValueError: if an input is not finite, ``radius <= 0`` or ``cap < 0``.
    """
    ci = loiter_circle(p_i, v_i, centre_i, loiter_radius_i)
    cj = loiter_circle(p_j, v_j, centre_j, loiter_radius_j)
    if ci is None and cj is None:
        return link_lifetime(p_i, v_i, p_j, v_j, radius, cap)
    values = (*p_i, *v_i, *p_j, *v_j, radius, cap)
    if not all(math.isfinite(x) for x in values):
        raise ValueError(f"llt_with_loiter: non-finite input {values}")
    if radius <= 0.0 or cap < 0.0:
        raise ValueError(f"llt_with_loiter: need radius > 0 and cap >= 0, got {radius}, {cap}")
    r2 = radius * radius
    if (p_i[0] - p_j[0]) ** 2 + (p_i[1] - p_j[1]) ** 2 > r2:
        return 0.0
    if ci is not None and cj is not None:
        gap = math.hypot(ci.centre[0] - cj.centre[0], ci.centre[1] - cj.centre[1])
        if gap + ci.radius + cj.radius <= radius:
            return cap
        lo, hi = 0.0, cap
        step = min(LOITER_STEP_S, ci.lap_s / LOITER_STEPS_PER_LAP, cj.lap_s / LOITER_STEPS_PER_LAP)
    else:
        circle, p, v = (ci, p_j, v_j) if ci is not None else (cj, p_i, v_i)
        assert circle is not None
        lo = _sure_stay_s(circle, p, v, radius, cap)
        hi = _sure_exit_s(circle, p, v, radius, cap)
        if lo >= hi:
            return min(lo, cap)
        step = min(LOITER_STEP_S, circle.lap_s / LOITER_STEPS_PER_LAP)

    def where(end: LoiterCircle | None, p: Vec2, v: Vec2, t: float) -> Vec2:
        return end.position(t) if end is not None else (p[0] + v[0] * t, p[1] + v[1] * t)

    def gap2(t: float) -> float:
        a, b = where(ci, p_i, v_i, t), where(cj, p_j, v_j, t)
        return (a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2

    n = math.ceil((hi - lo) / step)
    ts = np.minimum(lo + step * np.arange(n + 1, dtype=np.float64), hi)
    if ci is not None:
        xi, yi = ci.positions(ts)
    else:
        xi, yi = p_i[0] + v_i[0] * ts, p_i[1] + v_i[1] * ts
    if cj is not None:
        xj, yj = cj.positions(ts)
    else:
        xj, yj = p_j[0] + v_j[0] * ts, p_j[1] + v_j[1] * ts
    out = (xi - xj) ** 2 + (yi - yj) ** 2 > r2
    k = int(np.argmax(out))
    if not out[k]:
        return hi  # no exit seen before the bound (cap, or the sure exit)
    if k == 0:
        return lo  # cannot happen for lo > 0 (in range there); at t = 0 the check above held
    a, b = float(ts[k - 1]), float(ts[k])
    for _ in range(LOITER_BISECTIONS):
        mid = 0.5 * (a + b)
        if gap2(mid) > r2:
            b = mid
        else:
            a = mid
    return min(cap, max(0.0, a))


@dataclass(frozen=True, slots=True)
class NodeState:
    """What the source knows about one node of a route (from Hellos / Notify_Source).

    Attributes:
        node_id: the node's id.
        position: ``(x, y)``, metres.
        velocity: ``(ux, uy)``, m/s.
        energy_pct: residual battery ``En_i``, percent.
        il: interfering links ``IL_i`` (active links with an endpoint within range).
    """

    node_id: NodeId
    position: Vec2
    velocity: Vec2
    energy_pct: float
    il: int


@dataclass(frozen=True, slots=True)
class RouteMetrics:
    """Metrics of one route.

    Attributes:
        hop_count: ``HC_R``, links between source and destination (>= 1).
        il: ``IL_R``, sum of the nodes' IL.
        rlt_s: ``RLT_R``, minimum LLT over the route's links, seconds.
        en_pct: ``En_R``, minimum energy over the route's nodes (eq. 1), percent.
    """

    hop_count: int
    il: int
    rlt_s: float
    en_pct: float

    def __post_init__(self) -> None:
        if self.hop_count < 1 or self.il < 0:
            raise ValueError(f"RouteMetrics: need hop_count >= 1 and il >= 0, got {self}")


@dataclass(frozen=True, slots=True)
class CandidateRoute:
    """A route the source may select: its node ids (source first) and its metrics."""

    nodes: Path
    metrics: RouteMetrics

    def __post_init__(self) -> None:
        if len(self.nodes) != self.metrics.hop_count + 1:
            raise ValueError(
                f"CandidateRoute: {len(self.nodes)} nodes for {self.metrics.hop_count} hops"
            )


def route_metrics(states: Sequence[NodeState], radius: float, cap: float = 300.0) -> RouteMetrics:
    """Metrics of the route through ``states`` (source first, destination last).

    ``HC_R = len(states) - 1``; ``IL_R = sum IL_i``; ``RLT_R = min`` of :func:`link_lifetime`
    over consecutive pairs; ``En_R = min En_i`` over all nodes, source and destination
    included (eq. 1: ``N_R`` is the set of the route's nodes).

    Raises:
        ValueError: fewer than two nodes, or bad link-lifetime inputs.
    """
    if len(states) < 2:
        raise ValueError(f"route_metrics: a route needs >= 2 nodes, got {len(states)}")
    rlt = min(
        link_lifetime(s.position, s.velocity, t.position, t.velocity, radius, cap)
        for s, t in itertools.pairwise(states)
    )
    return RouteMetrics(
        hop_count=len(states) - 1,
        il=sum(s.il for s in states),
        rlt_s=rlt,
        en_pct=min(s.energy_pct for s in states),
    )


@dataclass(frozen=True, slots=True)
class PipeCostParams:
    """Route admission and cost parameters (paper, "Active Route Selection").

    Attributes:
        w1: weight of the hop-count term of eq. 4 (paper: 0.5).
        w2: weight of the interference term of eq. 4 (paper: 0.5); ``w1 + w2 = 1``.
        alpha: IL scaling factor of eq. 4 (paper: 0.3).
        hc_slack: only routes with ``HC_R <= HC_min + hc_slack`` are considered (paper: 3).
        ttl_s: data-packet TTL of the lifetime condition eq. 2, seconds (3 s).
        en_th_pct: energy threshold ``En_th``, percent (20 %).
        delta_e_pct: tolerance ``delta_e`` of eq. 3, percent. Paper: twice the per-second
            depletion rate. Default 0.03 % = 2 x 0.015 %/s, the level-flight drain at
            20 m/s of the project's default battery model (``EnergyConfig``).
    """

    w1: float = 0.5
    w2: float = 0.5
    alpha: float = 0.3
    hc_slack: int = 3
    ttl_s: float = 3.0
    en_th_pct: float = 20.0
    delta_e_pct: float = 0.03

    def __post_init__(self) -> None:
        if self.w1 < 0 or self.w2 < 0 or not math.isclose(self.w1 + self.w2, 1.0):
            raise ValueError(f"PipeCostParams: need w1, w2 >= 0, w1 + w2 = 1, got {self}")
        if self.alpha <= 0 or self.hc_slack < 0 or self.delta_e_pct < 0:
            raise ValueError(f"PipeCostParams: need alpha > 0, hc_slack, delta_e >= 0: {self}")

    @property
    def en_min_pct(self) -> float:
        """``En_th + delta_e``: a route needs ``En_R`` strictly above this (eq. 3)."""
        return self.en_th_pct + self.delta_e_pct


def meets_lifetime(metrics: RouteMetrics, params: PipeCostParams) -> bool:
    """Lifetime condition, eq. 2: ``RLT_R > TTL`` (strict)."""
    return metrics.rlt_s > params.ttl_s


def meets_energy(metrics: RouteMetrics, params: PipeCostParams) -> bool:
    """Energy condition, eq. 3: ``En_R > En_th + delta_e`` (strict)."""
    return metrics.en_pct > params.en_min_pct


def is_admissible(metrics: RouteMetrics, params: PipeCostParams) -> bool:
    """Both eq. 2 and eq. 3 hold: the route belongs to the set X."""
    return meets_lifetime(metrics, params) and meets_energy(metrics, params)


def route_cost(metrics: RouteMetrics, hc_min: int, il_min: int, params: PipeCostParams) -> float:
    """Cost, eq. 4: ``C_R = w1 HC_R / HC_min + w2 IL_R / (IL_min + alpha IL_R)``.

    ``hc_min`` and ``il_min`` are the minima over X (see :func:`select_route`). The paper
    assumes ``IL_min >= 2``; it leaves ``IL_R = IL_min = 0`` (0 / 0) open. Decision: the IL
    term is 0 when ``IL_R = 0`` (no interference is the best possible value; this can only
    happen when ``IL_min = 0``). With ``IL_min = 0`` and ``IL_R > 0`` the formula gives
    ``1 / alpha`` and is used as is.

    Raises:
        ValueError: ``hc_min < 1`` or ``il_min < 0``.
    """
    if hc_min < 1 or il_min < 0:
        raise ValueError(f"route_cost: need hc_min >= 1, il_min >= 0, got {hc_min}, {il_min}")
    hc_term = metrics.hop_count / hc_min
    il_term = 0.0 if metrics.il == 0 else metrics.il / (il_min + params.alpha * metrics.il)
    return params.w1 * hc_term + params.w2 * il_term


def select_route(
    candidates: Iterable[CandidateRoute], params: PipeCostParams
) -> tuple[CandidateRoute | None, dict[Path, float]]:
    """Pick the least-cost route ``R*``; return it (None if none qualifies) and the costs.

    1. X = candidates meeting eqs. 2 and 3 (:func:`is_admissible`).
    2. ``HC_min``, ``IL_min`` = minima over X (the paper's definition; so ``IL_min`` may come
       from a route that step 3 then drops).
    3. Consider only routes of X with ``HC_R <= HC_min + hc_slack``.
    4. Least ``C_R`` (eq. 4); ties (exactly equal floats) go to the lowest ``HC_R``, then to
       the lexicographically smallest node tuple.

    The returned dict maps the node tuple of every considered route (step 3) to its cost.
    If two candidates share a node tuple, the first one given wins (later ones are ignored).
    """
    admissible: dict[Path, CandidateRoute] = {}
    for cand in candidates:
        if cand.nodes not in admissible and is_admissible(cand.metrics, params):
            admissible[cand.nodes] = cand
    if not admissible:
        return None, {}
    hc_min = min(c.metrics.hop_count for c in admissible.values())
    il_min = min(c.metrics.il for c in admissible.values())
    considered = [c for c in admissible.values() if c.metrics.hop_count <= hc_min + params.hc_slack]
    costs = {c.nodes: route_cost(c.metrics, hc_min, il_min, params) for c in considered}
    chosen = min(considered, key=lambda c: (costs[c.nodes], c.metrics.hop_count, c.nodes))
    return chosen, costs


def pipe_routes(
    graph: nx.Graph, source: NodeId, dest: NodeId, hc_slack: int, limit: int | None = None
) -> list[Path]:
    """The simple paths from ``source`` to ``dest`` with ``HC <= HC_min + hc_slack``.

    ``graph`` is the pipe (undirected; nodes are ids). ``HC_min`` is the BFS hop distance.
    The order is deterministic: by hop count, then lexicographically by node tuple. No
    path gives ``[]``.

    ``limit`` bounds the search to that many paths, fewest hops first (Yen's algorithm,
    :func:`~uav_agent.routing.k_paths.shortest_simple_paths`, networkx's order). Why: a
    dense pipe around a long route holds hundreds of thousands of paths within the slack,
    and listing them all costs seconds per Notify_Source; the cost of eq. 4 grows with HC,
    so the best routes are among the shortest. Among paths of the same hop count at the
    limit, Yen's order (deterministic for a graph built in a deterministic order) decides
    which are kept. None: every path.

    Raises:
        ValueError: ``source == dest``, ``hc_slack < 0`` or ``limit < 1``.
        networkx.NodeNotFound: ``source`` or ``dest`` is not in the graph.
    """
    import networkx as nx  # lazily: most agents never build a pipe

    if source == dest or hc_slack < 0 or (limit is not None and limit < 1):
        raise ValueError(
            f"pipe_routes: need source != dest, hc_slack >= 0 ({hc_slack}), limit >= 1 ({limit})"
        )
    try:
        hc_min = int(nx.shortest_path_length(graph, source, dest))
    except nx.NetworkXNoPath:
        return []
    paths: list[Path]
    if limit is None:
        paths = [
            tuple(p) for p in nx.all_simple_paths(graph, source, dest, cutoff=hc_min + hc_slack)
        ]
    else:
        paths = []
        adjacency = {n: list(nbrs) for n, nbrs in graph.adjacency()}
        for p in shortest_simple_paths(adjacency, source, dest, hc_min + hc_slack):
            if len(paths) >= limit:
                break
            paths.append(tuple(p))
    return sorted(paths, key=lambda p: (len(p), p))


def candidates_from_states(
    paths: Iterable[Path],
    states: Mapping[NodeId, NodeState],
    radius: float,
    cap: float = 300.0,
) -> list[CandidateRoute]:
    """Candidate routes for ``paths`` (e.g. from :func:`pipe_routes`), metrics from ``states``.

    Raises:
        KeyError: a path's node has no state.
    """
    return [CandidateRoute(p, route_metrics([states[n] for n in p], radius, cap)) for p in paths]
