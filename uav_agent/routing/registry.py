"""Routing schemes by name (the scenario's ``routing.scheme``)."""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np

from uav_agent.routing.aodv import AodvRouting
from uav_agent.routing.base import NodeView, RoutingParams, RoutingScheme
from uav_agent.routing.pipe import PipeRouting
from uav_agent.routing.relay import RelayRouting
from uav_agent.routing.tc_pipe import TcPipeRouting

SchemeFactory = Callable[[NodeView, RoutingParams, np.random.Generator], RoutingScheme]

ROUTING_SCHEMES: Mapping[str, SchemeFactory] = {
    "aodv": AodvRouting,
    "pipe": PipeRouting,
    "tc-pipe": TcPipeRouting,
    "relay": RelayRouting,
    "concov-pipe": PipeRouting,
}


def create_routing(
    scheme: str, node: NodeView, params: RoutingParams, rng: np.random.Generator
) -> RoutingScheme:
    try:
        factory = ROUTING_SCHEMES[scheme]
    except KeyError:
        known = ", ".join(sorted(ROUTING_SCHEMES))
        raise ValueError(f"unknown routing scheme {scheme!r} (known: {known})") from None
    return factory(node, params, rng)
