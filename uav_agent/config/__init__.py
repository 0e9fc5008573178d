"""Scenario configuration: a frozen, documented tree of parameters loaded from YAML.

    from uav_agent.config import load_scenario
    scenario = load_scenario("scenarios/c4.yaml", overrides=["swarm.uavs=50"])
    scenario.routing.scheme, scenario.mobility_model, scenario.target_positions

Every refusal (unknown key, wrong type, out-of-range value, unknown name, broken constraint
between fields) is one :class:`ScenarioError` line naming the file and the dotted field.
"""

from uav_agent.config.enums import MobilityModel, PheromoneMerge, RoutingScheme, TargetSet
from uav_agent.config.errors import ScenarioError
from uav_agent.config.loader import (
    load_scenario,
    parse_override,
    scenario_from_dict,
    with_overrides,
)
from uav_agent.config.params import Param, Problem
from uav_agent.config.protocols import HelloConfig, MobilityConfig, RadioConfig, RoutingConfig
from uav_agent.config.render import dump_scenario_yaml, scenario_to_dict
from uav_agent.config.schema import SCHEME_MOBILITY, Scenario
from uav_agent.config.sections import (
    EnergyConfig,
    FailuresConfig,
    RunConfig,
    SwarmConfig,
    TargetsConfig,
    WorldConfig,
)
from uav_agent.config.targets import TARGET_SETS, Position, target_set_positions

__all__ = [
    "SCHEME_MOBILITY",
    "TARGET_SETS",
    "EnergyConfig",
    "FailuresConfig",
    "HelloConfig",
    "MobilityConfig",
    "MobilityModel",
    "Param",
    "PheromoneMerge",
    "Position",
    "Problem",
    "RadioConfig",
    "RoutingConfig",
    "RoutingScheme",
    "RunConfig",
    "Scenario",
    "ScenarioError",
    "SwarmConfig",
    "TargetSet",
    "TargetsConfig",
    "WorldConfig",
    "dump_scenario_yaml",
    "load_scenario",
    "parse_override",
    "scenario_from_dict",
    "scenario_to_dict",
    "target_set_positions",
    "with_overrides",
]
