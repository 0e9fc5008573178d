"""Routing: pure route metrics and route selection for Pipe routing (sans-IO)."""

from uav_agent.routing.metrics import (
    CandidateRoute,
    NodeState,
    PipeCostParams,
    RouteMetrics,
    candidates_from_states,
    is_admissible,
    link_lifetime,
    meets_energy,
    meets_lifetime,
    pipe_routes,
    route_cost,
    route_metrics,
    select_route,
)

__all__ = [
    "CandidateRoute",
    "NodeState",
    "PipeCostParams",
    "RouteMetrics",
    "candidates_from_states",
    "is_admissible",
    "link_lifetime",
    "meets_energy",
    "meets_lifetime",
    "pipe_routes",
    "route_cost",
    "route_metrics",
    "select_route",
]
