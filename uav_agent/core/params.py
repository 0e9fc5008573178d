"""The agent core's parameters, and how a scenario file sets them."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from uav_agent.config import Scenario
from uav_agent.config.enums import (
    AvoidancePush,
    BsConnectivity,
    MobilityModel,
    PheromoneMerge,
)
from uav_agent.mesh.neighbours import NeighbourParams
from uav_agent.mobility.bscap import BscapParams
from uav_agent.mobility.concov import ConcovParams
from uav_agent.mobility.grid import Grid, Vec2
from uav_agent.mobility.random_waypoint import RandomWaypointParams
from uav_agent.radio.layer import RadioParams
from uav_agent.routing.base import RoutingParams
from uav_agent.routing.metrics import PipeCostParams
from uav_agent.routing.relay import RelayParams

PLANNED_MAP_MAX_AGE_PERIODS = 3.0
"""The gossip rule's planned map forgets a report this many Hello periods old (6 s at 2 s):
shorter, a UAV forgets the far side of its own swarm; longer, it counts UAVs that have left
(docs/bscap.md, "Where the distributed rule's answers differ")."""


@dataclass(frozen=True, slots=True)
class AgentParams:
    """Everything one agent (or the BS role) needs to know before take-off."""

    grid: Grid = field(default_factory=Grid)
    bs_position: Vec2 = (3000.0, 200.0)
    radio_range_m: float = 1000.0
    altitude_m: float = 300.0
    mobility_model: str = "bs-cap"
    mobility_params: Any = None
    """The model's parameter dataclass (BscapParams, ConcovParams, ...); None: its defaults."""
    evaporation: float = 0.006
    diffusion: float = 0.006
    pheromone_period_s: float = 1.0
    whole_map_merge: bool = False
    map_share_bits: int = 6
    """Bits per cell of the whole-map share: 6 (type 8) or 8 or 16 (the wide share, type 11)."""
    neighbours: NeighbourParams = field(default_factory=NeighbourParams)
    control_period_s: float = 1.0
    """How often the mobility model is asked where to fly, seconds."""
    aim_beyond_m: float = 500.0
    """A GoTo commands a guided target this far beyond the waypoint, on the line from the UAV.

    ArduPlane flies a guided target by circling it at WP_LOITER_RAD, so it never passes
    within a 50 m acceptance radius of the target itself; aiming past the waypoint makes the
    plane fly straight through it, and the agent replans when it gets there.
    """
    loiter_radius_m: float = 100.0
    """Radius a target UAV circles its target at, metres."""
    start_time_s: float = 0.0
    routing: RoutingParams = field(default_factory=RoutingParams)
    radio: RadioParams = field(default_factory=RadioParams)
    metrics_window: tuple[float, float] = (1000.0, 3000.0)
    """Packets generated in this window are the ones the metrics count (accounting only)."""
    mask_half_cells: tuple[int, int] = (10, 5)
    """TC-Pipe mask: cells each side of the centre along its long and short sides."""
    energy_threshold_pct: float = 20.0
    """En_th: below it a UAV leaves routes (and with ``return_to_bs`` flies home)."""
    return_to_bs_below_threshold: bool = False
    relay: RelayParams = field(default_factory=RelayParams)
    """The Relay scheme's circle and role parameters (handed to the UAV's RelayRouting)."""

    @property
    def reads_planned_views(self) -> bool:
        """Whether the mobility model reads the neighbours' plans (planned hop counts and
        two-hop planned points) from its views: only BS-CAP's distributed rule does."""
        m = self.mobility_params
        return isinstance(m, BscapParams) and m.connectivity is BsConnectivity.DISTRIBUTED

    @property
    def gossips_plans(self) -> bool:
        """Whether nodes keep and share a planned map (planned-points shares): under BS-CAP's
        gossip rule only. The BS takes part too, as a relay of the reports."""
        m = self.mobility_params
        return isinstance(m, BscapParams) and m.connectivity is BsConnectivity.GOSSIP

    @property
    def planned_map_max_age_s(self) -> float:
        """How long a report in the planned map stands: ``PLANNED_MAP_MAX_AGE_PERIODS`` Hello
        periods (a report is refreshed by every periodic share, one period per hop at most)."""
        return PLANNED_MAP_MAX_AGE_PERIODS * self.neighbours.hello_period_s

    @property
    def oracle_connectivity(self) -> bool:
        """Whether the mobility model uses the named oracle (BS-CAP's published rule): the
        engine, or the ground station in SITL, then hands every agent the global view."""
        return bool(getattr(self.mobility_params, "oracle_connectivity", False))


def agent_params_from_scenario(s: Scenario) -> AgentParams:
    m = s.mobility
    grid = Grid(width_m=s.world.width_m, height_m=s.world.height_m, cell_m=s.world.cell_m)
    bs = (float(s.world.bs_position_m[0]), float(s.world.bs_position_m[1]))
    model = s.mobility_model
    params: Any
    # Every model takes the same collision-avoidance settings.
    avoidance: dict[str, Any] = {
        "avoidance_enabled": m.avoidance_enabled,
        "avoidance_distance_m": m.avoidance_distance_m,
        "avoidance_lookahead_s": m.avoidance_lookahead_s,
        "avoidance_away_m": m.avoidance_away_m,
        "avoidance_forward_m": m.avoidance_forward_m,
        "avoidance_push_away": m.avoidance_push is AvoidancePush.AWAY,
    }
    if model is MobilityModel.BS_CAP:
        params = BscapParams(
            radio_range_m=s.world.radio_range_m,
            beta=m.beta,
            bs_position=bs,
            acceptance_radius_m=m.acceptance_radius_m,
            pass_radius_m=m.pass_radius_m,
            acceptance_lookahead_s=m.acceptance_lookahead_s,
            edge_margin_m=m.edge_margin_m,
            degree_full_weight_fraction=m.degree_full_weight_fraction,
            candidate_step_cells=m.candidate_step_cells,
            candidate_turns_deg=tuple(m.candidate_turns_deg),
            evaporation=m.evaporation,
            diffusion=m.diffusion,
            whole_map_merge=m.merge is PheromoneMerge.WHOLE_MAP,
            connectivity=m.connectivity,
            planned_range_fraction=m.planned_range_fraction,
            return_to_bs_without_route=m.return_to_bs_without_route,
            **avoidance,
        )
    elif model is MobilityModel.CONCOV:
        params = ConcovParams(
            radio_range_m=s.world.radio_range_m,
            omega=m.concov_omega,
            explore_directions=m.concov_explore_directions,
            explore_ranges_m=tuple(m.concov_explore_ranges_m),
            explore_persistence=m.concov_explore_persistence,
            separation_m=m.concov_separation_m,
            separation_gain=m.concov_separation_gain,
            edge_range_m=m.concov_edge_range_m,
            edge_gain=m.concov_edge_gain,
            cohesion_on_fraction=m.concov_cohesion_on_fraction,
            cohesion_llt_s=m.concov_cohesion_llt_s,
            cohesion_gain=m.concov_cohesion_gain,
            lookahead_m=m.concov_lookahead_m,
            **avoidance,
        )
    else:
        params = RandomWaypointParams(
            acceptance_radius_m=m.acceptance_radius_m,
            pass_radius_m=m.pass_radius_m,
            **avoidance,
        )
    h = s.hello
    r = s.routing
    radio = s.radio
    routing = RoutingParams(
        scheme=str(r.scheme.value),
        cost=PipeCostParams(
            w1=r.w1,
            w2=r.w2,
            alpha=r.alpha,
            hc_slack=r.hc_slack,
            ttl_s=radio.ttl_s,
            en_th_pct=r.en_th_pct,
            delta_e_pct=s.delta_e_pct,
        ),
        grid=grid,
        radio_range_m=s.world.radio_range_m,
        llt_cap_s=r.llt_cap_s,
        bs_position=bs,
        pipe_hops=r.pipe_hops,
        notify_period_s=r.notify_period_s,
        rrep_window_s=r.rrep_window_s,
        bs_answer_window_s=r.bs_answer_window_s,
        node_traversal_time_s=r.node_traversal_time_s,
        net_diameter_hops=r.net_diameter_hops,
        rreq_retries=r.rreq_retries,
        discovery_holdoff_s=r.discovery_holdoff_s,
        rreq_distance_slack_m=r.rreq_distance_slack_m,
        rreq_cache_s=r.rreq_cache_s,
        tc_threshold=r.tc_threshold,
        mask_range_factor=r.mask_range_factor,
        max_pipe_routes=r.max_pipe_routes,
        active_link_window_s=h.period_s,
    )
    radio_params = RadioParams(
        channel_rate_mbps=radio.channel_rate_mbps,
        packet_bytes=radio.packet_bytes,
        ttl_s=radio.ttl_s,
        data_rate_mbps=radio.data_rate_mbps,
        queue_limit_packets=radio.queue_limit_packets,
        interference_hops=radio.interference_hops,
        min_control_slots=radio.min_control_slots,
        mac_retry_limit=radio.mac_retry_limit,
        mac_frame_s=radio.mac_frame_s,
        max_hold_s=radio.max_hold_s,
        active_link_window_s=h.period_s,
    )
    return AgentParams(
        grid=grid,
        bs_position=bs,
        radio_range_m=s.world.radio_range_m,
        altitude_m=s.swarm.altitude_m,
        mobility_model=str(model.value),
        mobility_params=params,
        evaporation=m.evaporation,
        diffusion=m.diffusion,
        pheromone_period_s=m.pheromone_period_s,
        whole_map_merge=m.merge is PheromoneMerge.WHOLE_MAP,
        map_share_bits=m.map_share_bits,
        neighbours=NeighbourParams(
            hello_period_s=h.period_s,
            hello_jitter_s=h.jitter_s,
            missed_periods=h.missed_periods,
            max_hop_count=h.max_hop_count,
            expiry_grace_s=h.expiry_grace_s,
            route_timeout_periods=h.route_timeout_periods,
            triggered_gap_s=h.triggered_gap_s,
            planned_seq_slack=h.planned_seq_slack,
        ),
        loiter_radius_m=s.swarm.loiter_radius_m,
        control_period_s=m.control_period_s,
        aim_beyond_m=m.aim_beyond_m,
        routing=routing,
        radio=radio_params,
        metrics_window=(s.run.metrics_start_s, s.run.metrics_end_s),
        mask_half_cells=s.mask_half_cells,
        energy_threshold_pct=r.en_th_pct,
        return_to_bs_below_threshold=s.energy.return_to_bs,
        relay=RelayParams(
            max_bank_deg=s.swarm.max_bank_deg,
            radius_factor=r.relay_radius_factor,
            min_radius_cells=r.relay_min_radius_cells,
            settle_lag_s=r.relay_settle_lag_s,
            tangent_lag_s=r.relay_tangent_lag_s,
            link_margin_m=r.relay_link_margin_m,
            source_radius_m=s.swarm.loiter_radius_m,
            hold_s=r.relay_hold_s,
        ),
    )
