"""Routing: route metrics and selection for Pipe routing, and the routing schemes (AODV,
Pipe, TC-Pipe, Relay, ConCov-Pipe) as sans-IO state machines, chosen by name."""

from uav_agent.routing.aodv import AodvRouting
from uav_agent.routing.base import (
    FlowState,
    NodeView,
    OwnState,
    RoutingParams,
    RoutingScheme,
)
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
from uav_agent.routing.pipe import PipeRouting
from uav_agent.routing.registry import ROUTING_SCHEMES, create_routing
from uav_agent.routing.relay import RelayRouting
from uav_agent.routing.tc_pipe import TcPipeRouting

__all__ = [
    "ROUTING_SCHEMES",
    "AodvRouting",
    "CandidateRoute",
    "FlowState",
    "NodeState",
    "NodeView",
    "OwnState",
    "PipeCostParams",
    "PipeRouting",
    "RelayRouting",
    "RouteMetrics",
    "RoutingParams",
    "RoutingScheme",
    "TcPipeRouting",
    "candidates_from_states",
    "create_routing",
    "is_admissible",
    "link_lifetime",
    "meets_energy",
    "meets_lifetime",
    "pipe_routes",
    "route_cost",
    "route_metrics",
    "select_route",
]
