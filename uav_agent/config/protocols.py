"""Scenario sections for the protocols: mobility, Hello, routing and the radio/MAC layer.

Values are those of the paper and of the project's algorithms.md (BS-CAP's published code
where the paper cites it; a documented decision where no source settles a point).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

from uav_agent.config.enums import (
    AvoidancePush,
    BsConnectivity,
    MobilityModel,
    PheromoneMerge,
    RoutingScheme,
)
from uav_agent.config.params import Param

__all__ = ["HelloConfig", "MobilityConfig", "RadioConfig", "RoutingConfig"]


@dataclass(frozen=True, slots=True, kw_only=True)
class MobilityConfig:
    """BS-CAP (repel pheromone + connectivity), ConCov and random-waypoint parameters."""

    model: Annotated[
        MobilityModel,
        Param(
            "1",
            "Mobility model; auto = the routing scheme's own (concov for concov-pipe, "
            "bs-cap otherwise). Read Scenario.mobility_model for the model in effect.",
        ),
    ] = MobilityModel.AUTO
    evaporation: Annotated[
        float, Param("1", "Pheromone evaporation E per update (paper: 0.006).", ge=0, le=1)
    ] = 0.006
    diffusion: Annotated[
        float, Param("1", "Pheromone diffusion D per update (paper: 0.006).", ge=0, le=1)
    ] = 0.006
    pheromone_period_s: Annotated[
        float, Param("s", "Period of the evaporation/diffusion update.", gt=0)
    ] = 1.0
    pheromone_deposit: Annotated[
        float, Param("1", "Value a cell of a UAV's map is set to when it enters it.", gt=0, le=1)
    ] = 1.0
    merge: Annotated[
        PheromoneMerge,
        Param(
            "1",
            "patch: Hellos carry the patch_cells x patch_cells cells around the sender "
            "(paper); whole-map: the whole map (BS-CAP's published code).",
        ),
    ] = PheromoneMerge.PATCH
    patch_cells: Annotated[
        int, Param("cells", "Side of the pheromone patch in a Hello; odd.", ge=1)
    ] = 5
    map_share_bits: Annotated[
        int,
        Param(
            "bits",
            "whole-map: bits per cell of the shared map, 6 (the Hello's code) or 8 or 16 (the "
            "wide share; BS-CAP's code shares full precision, and 6-bit floors hide cells "
            "visited over about 11 minutes earlier).",
            ge=6,
            le=16,
        ),
    ] = 6
    beta: Annotated[
        float,
        Param("1", "Connectivity weight: alpha(deg) = deg / beta for deg <= beta.", gt=0, le=3),
    ] = 1.5
    degree_full_weight_fraction: Annotated[
        float,
        Param(
            "1",
            "A neighbour within this fraction of R of a candidate counts 1 towards its degree; "
            "the weight then falls linearly to 0 at R.",
            gt=0,
            lt=1,
        ),
    ] = 0.6
    candidate_step_cells: Annotated[
        int, Param("cells", "Candidate waypoints are this many cells away.", ge=1)
    ] = 2
    candidate_turns_deg: Annotated[
        tuple[float, ...],
        Param(
            "deg",
            "Candidate directions relative to the current heading sector, clockwise.",
            ge=-180,
            le=180,
        ),
    ] = (-90.0, -45.0, 0.0, 45.0, 90.0)
    acceptance_radius_m: Annotated[
        float, Param("m", "A new waypoint is chosen within this distance of the current one.", gt=0)
    ] = 50.0
    control_period_s: Annotated[
        float,
        Param("s", "How often the agent asks its mobility model where to fly.", gt=0, le=10),
    ] = 1.0
    aim_beyond_m: Annotated[
        float,
        Param(
            "m",
            "A go-to commands the autopilot's guided target this far beyond the waypoint, so "
            "that an ArduPlane (which circles a guided target) flies through the waypoint.",
            ge=0,
        ),
    ] = 500.0
    pass_radius_m: Annotated[
        float,
        Param(
            "m",
            "A waypoint left behind within this distance also counts as reached (a fixed wing "
            "at its bank limit cannot always pass within the acceptance radius).",
            gt=0,
        ),
    ] = 250.0
    edge_margin_m: Annotated[
        float,
        Param(
            "m",
            "Within this distance of the map edge (and at start) the least-pheromone of all "
            "eight directions is taken.",
            ge=0,
        ),
    ] = 40.0
    avoidance_enabled: Annotated[
        bool, Param("1", "Whether UAVs insert avoidance waypoints around close neighbours.")
    ] = True
    avoidance_distance_m: Annotated[
        float,
        Param("m", "Avoid when a neighbour's predicted position comes this close.", ge=0),
    ] = 280.0
    avoidance_lookahead_s: Annotated[
        float, Param("s", "How far ahead own and neighbour positions are predicted.", ge=0)
    ] = 1.0
    avoidance_away_m: Annotated[
        float, Param("m", "Avoidance waypoint offset away from the neighbour.", gt=0)
    ] = 60.0
    avoidance_forward_m: Annotated[
        float, Param("m", "Avoidance waypoint offset along the own heading.", ge=0)
    ] = 60.0
    avoidance_push: Annotated[
        AvoidancePush,
        Param(
            "1",
            "sideways: the away offset across the own heading only (a fixed wing cannot back "
            "off); away: the whole vector away from the neighbour, as BS-CAP's published code.",
        ),
    ] = AvoidancePush.SIDEWAYS
    acceptance_lookahead_s: Annotated[
        float,
        Param(
            "s",
            "A waypoint also counts as reached when the position predicted this far ahead is "
            "within the acceptance radius (BS-CAP's published code: 1 s; 0: the current "
            "position only).",
            ge=0,
            le=10,
        ),
    ] = 0.0
    return_to_bs_without_route: Annotated[
        bool,
        Param(
            "1",
            "BS-CAP: a UAV with no route at all heads for the BS instead of taking the "
            "unmasked best score.",
        ),
    ] = False
    connectivity: Annotated[
        BsConnectivity,
        Param(
            "1",
            "BS-CAP's BS-connectivity rule: oracle = the published rule on the global graph of "
            "every UAV's next waypoint (ground truth, a simulation device; the paper's numbers "
            "come from it), distributed = planned hop counts from the UAV's own Hellos, "
            "gossip = the published test on the next waypoints the UAV has heard of "
            "(relayed planned-points shares), one-hop = the earlier local rule.",
        ),
    ] = BsConnectivity.DISTRIBUTED
    planned_range_fraction: Annotated[
        float,
        Param(
            "1",
            "Distributed rule: a candidate counts as BS-connected within this fraction of R of a "
            "counted planned point (its Hello-borne knowledge is up to a Hello old; < 1 keeps a "
            "margin for what moved since). 0.92 came closest to the oracle (docs/bscap.md).",
            gt=0,
            le=1,
        ),
    ] = 0.92
    concov_omega: Annotated[
        float,
        Param(
            "1",
            "ConCov: weight of cohesion; 1 - omega weighs exploration + separation (paper: 0.5).",
            ge=0,
            le=1,
        ),
    ] = 0.5
    concov_explore_directions: Annotated[
        int,
        Param("1", "ConCov: compass directions the exploration term compares.", ge=1),
    ] = 16
    concov_explore_ranges_m: Annotated[
        tuple[float, ...],
        Param(
            "m",
            "ConCov: distances along each direction at which the own pheromone map is read.",
            gt=0,
        ),
    ] = (200.0, 400.0, 600.0)
    concov_explore_persistence: Annotated[
        float,
        Param(
            "1",
            "ConCov: bonus x cos(direction - heading) added to a direction's novelty (in "
            "[0, 1]), so a UAV holds its line over uniform ground.",
            ge=0,
        ),
    ] = 0.2
    concov_separation_m: Annotated[
        float,
        Param("m", "ConCov: sensing-overlap distance; neighbours closer than this repel.", gt=0),
    ] = 400.0
    concov_separation_gain: Annotated[
        float,
        Param("1", "ConCov: push of a neighbour at distance 0 (falls linearly to 0).", ge=0),
    ] = 1.0
    concov_edge_range_m: Annotated[
        float, Param("m", "ConCov: the map edges repel within this distance.", gt=0)
    ] = 200.0
    concov_edge_gain: Annotated[
        float, Param("1", "ConCov: push of an edge at distance 0 (falls linearly to 0).", ge=0)
    ] = 2.0
    concov_cohesion_on_fraction: Annotated[
        float,
        Param(
            "1",
            "ConCov: cohesion toward the lowest-hop neighbour starts when it is this fraction "
            "of R away, rising linearly to concov_cohesion_gain at R.",
            gt=0,
            lt=1,
        ),
    ] = 0.8
    concov_cohesion_llt_s: Annotated[
        float,
        Param(
            "s",
            "ConCov: cohesion also acts when that link's predicted lifetime is below this "
            "(0: distance only).",
            ge=0,
        ),
    ] = 5.0
    concov_cohesion_gain: Annotated[
        float, Param("1", "ConCov: cohesion at the range limit (or a link lifetime of 0).", ge=0)
    ] = 1.0
    concov_lookahead_m: Annotated[
        float, Param("m", "ConCov: the waypoint is this far along the resultant force.", gt=0)
    ] = 200.0


@dataclass(frozen=True, slots=True, kw_only=True)
class HelloConfig:
    """The periodic Hello every UAV and the BS broadcast (neighbours, pheromone, hop count)."""

    period_s: Annotated[float, Param("s", "Hello period (BS-CAP's published setting).", gt=0)] = 2.0
    jitter_s: Annotated[
        float, Param("s", "Each interval is period_s + U(-jitter_s, +jitter_s); < period_s.", ge=0)
    ] = 0.2
    missed_periods: Annotated[
        int, Param("1", "A neighbour is dropped after this many missed periods.", ge=1)
    ] = 2
    expiry_grace_s: Annotated[
        float,
        Param(
            "s",
            "Extra silence allowed before the drop, so a late jittered Hello is no false drop.",
            ge=0,
        ),
    ] = 0.2
    max_hop_count: Annotated[
        int,
        Param(
            "hops",
            "Largest hop count to the BS a Hello announces (4-bit field); more = none.",
            ge=1,
            le=254,
        ),
    ] = 15
    route_timeout_periods: Annotated[
        int,
        Param(
            "1",
            "A route to the BS lapses when no newer BS sequence number arrived for this many "
            "Hello periods (plus the jitter). 3 flaps on chains deeper than 4 hops.",
            ge=1,
        ),
    ] = 4
    triggered_gap_s: Annotated[
        float,
        Param(
            "s",
            "A UAV whose next waypoint or planned hop count changed sends an extra (triggered) "
            "Hello, at least this long after its previous Hello; 0 turns triggered Hellos off.",
            ge=0,
        ),
    ] = 0.5
    planned_seq_slack: Annotated[
        int,
        Param(
            "1",
            "BS-CAP's distributed rule: a neighbour's planned route counts only if it rests on a "
            "BS sequence number at most this many behind the freshest known (0: the freshest).",
            ge=0,
        ),
    ] = 0

    @property
    def neighbor_timeout_s(self) -> float:
        """Silence after which a neighbour is dropped (4.2 s): missed periods + grace."""
        return self.missed_periods * self.period_s + self.expiry_grace_s


@dataclass(frozen=True, slots=True, kw_only=True)
class RoutingConfig:
    """Route discovery, route cost, pipe maintenance and topology control (paper eqs. 1-4)."""

    scheme: Annotated[
        RoutingScheme, Param("1", "Routing scheme: aodv, pipe, tc-pipe, relay or concov-pipe.")
    ] = RoutingScheme.TC_PIPE
    w1: Annotated[
        float, Param("1", "Route cost weight of HC_R / HC_min; w1 + w2 = 1.", ge=0, le=1)
    ] = 0.5
    w2: Annotated[
        float, Param("1", "Route cost weight of IL_R / (IL_min + alpha IL_R).", ge=0, le=1)
    ] = 0.5
    alpha: Annotated[
        float, Param("1", "Scaling of IL_R in the denominator of the IL cost term.", gt=0)
    ] = 0.3
    hc_slack: Annotated[
        int, Param("hops", "Only routes with HC_R <= HC_min + hc_slack are considered.", ge=0)
    ] = 3
    pipe_hops: Annotated[
        int, Param("hops", "The pipe is the route's nodes and their neighbours within this.", ge=0)
    ] = 2
    notify_period_s: Annotated[
        float, Param("s", "Period of the BS's Notify_Source with the pipe topology.", gt=0)
    ] = 2.0
    rrep_window_s: Annotated[
        float,
        Param(
            "s", "The source collects RREPs this long after the first; > bs_answer_window_s.", gt=0
        ),
    ] = 0.5
    bs_answer_window_s: Annotated[
        float,
        Param(
            "s", "The BS answers every distinct RREQ copy arriving this long after the first.", ge=0
        ),
    ] = 0.1
    node_traversal_time_s: Annotated[
        float,
        Param(
            "s",
            "RFC 3561 NODE_TRAVERSAL_TIME. The wait for an RREP after attempt k of a discovery "
            "is NET_TRAVERSAL_TIME x 2^k, NET_TRAVERSAL_TIME = 2 x this x net_diameter_hops.",
            gt=0,
        ),
    ] = 0.04
    net_diameter_hops: Annotated[
        int,
        Param(
            "hops",
            "RFC 3561 NET_DIAMETER: the most hops an RREQ travels (RFC: 35; 15 spans the map "
            "at 1 km range with detours).",
            ge=1,
        ),
    ] = 15
    rreq_retries: Annotated[
        int, Param("1", "RREQ retries before a discovery is given up (RFC 3561: 2).", ge=0)
    ] = 2
    discovery_holdoff_s: Annotated[
        float,
        Param(
            "s",
            "Wait after a discovery is given up before the next one (RFC 3561: none; a "
            "continuous flow always has data to send).",
            ge=0,
        ),
    ] = 0.0
    rreq_distance_slack_m: Annotated[
        float,
        Param(
            "m",
            "Pipe: a UAV forwards an RREQ only if it is less than this much farther from the "
            "BS than the node it heard it from (0: strictly closer).",
            ge=0,
        ),
    ] = 250.0
    rreq_cache_s: Annotated[
        float, Param("s", "Lifetime of an (origin, RREQ id) entry for duplicate suppression.", gt=0)
    ] = 6.0
    max_pipe_routes: Annotated[
        int,
        Param(
            "routes",
            "A pipe search weighs at most this many routes, fewest hops first (a dense pipe "
            "holds far more within the hop slack).",
            ge=1,
        ),
    ] = 64
    tc_threshold: Annotated[
        int,
        Param("1", "TC-Pipe Th: a route node with <= Th other neighbours announces a mask.", ge=0),
    ] = 2
    mask_range_factor: Annotated[
        float,
        Param("1", "Mask side L = factor * R; the mask is 2L x L (paper: L = R).", gt=0),
    ] = 1.0
    llt_cap_s: Annotated[
        float, Param("s", "Link lifetime when relative velocity is near zero.", gt=0)
    ] = 300.0
    en_th_pct: Annotated[
        float,
        Param(
            "%",
            "En_th: under the Pipe schemes and Relay nodes at or below it neither forward RREQs "
            "nor stay on routes (AODV, the baseline, has no energy rule).",
            ge=0,
            le=100,
        ),
    ] = 20.0
    delta_e_factor: Annotated[
        float,
        Param("1", "delta_e = factor * per-second drain in level flight (paper: twice).", ge=0),
    ] = 2.0
    relay_radius_factor: Annotated[
        float,
        Param(
            "1",
            "Relay: a relay circles its own position at this x v^2 / (g tan max_bank), the "
            "smallest radius the plane holds steadily ...",
            gt=1,
        ),
    ] = 1.1
    relay_min_radius_cells: Annotated[
        float, Param("cells", "Relay: ... and at least this many cells.", ge=0)
    ] = 0.5
    relay_settle_lag_s: Annotated[
        float,
        Param(
            "s",
            "Relay: joining its circle from the centre, a plane gets max(r, 2 r_min) + this "
            "much flight from it (fw_sim: up to 1.5 s at 15-40 m/s).",
            ge=0,
        ),
    ] = 1.6
    relay_tangent_lag_s: Annotated[
        float,
        Param(
            "s",
            "Relay: a new relay circles through its position, tangent to its track; it gets "
            "r + this much flight from the centre (fw_sim: up to 1.03 s at 15-40 m/s).",
            ge=0,
        ),
    ] = 1.1
    relay_link_margin_m: Annotated[
        float,
        Param(
            "m",
            "Relay: a route link must stay this much inside R while both ends loiter "
            "(centre distance + both reaches <= R - margin).",
            ge=0,
        ),
    ] = 50.0
    relay_hold_s: Annotated[
        float,
        Param(
            "s",
            "Relay: a relay that carried none of its flow's data for this long leaves the role "
            "(a RERR does not release it; a lost route neighbour or low energy does).",
            gt=0,
        ),
    ] = 30.0


@dataclass(frozen=True, slots=True, kw_only=True)
class RadioConfig:
    """Channel, data traffic and the demand-based distributed TDMA MAC."""

    channel_rate_mbps: Annotated[float, Param("Mbit/s", "Channel bit rate.", gt=0)] = 11.0
    packet_bytes: Annotated[int, Param("B", "Data packet size (paper: 1.5 kB).", ge=1)] = 1500
    ttl_s: Annotated[
        float, Param("s", "Data packet time to live; queued past it = dropped, lost.", gt=0)
    ] = 3.0
    data_rate_mbps: Annotated[
        float,
        Param("Mbit/s", "Constant bit rate per target (paper studies 1 - 3.5).", gt=0),
    ] = 2.0
    queue_limit_packets: Annotated[
        int, Param("packets", "MAC queue capacity (paper: large); TTL bounds it first.", ge=1)
    ] = 10000
    interference_hops: Annotated[
        int, Param("hops", "Nodes within this many hops share slots; reused beyond.", ge=1)
    ] = 2
    min_control_slots: Annotated[
        int, Param("1", "Slots per frame a node keeps for control traffic.", ge=0)
    ] = 1
    mac_retry_limit: Annotated[
        int,
        Param("1", "Retransmissions of an unacknowledged unicast before a link break.", ge=0),
    ] = 3
    mac_frame_s: Annotated[
        float,
        Param(
            "s",
            "TDMA frame: slots are shared out once a frame, and a packet crosses at most one "
            "hop a frame (so delay is quantised to this per hop).",
            gt=0,
            le=1,
        ),
    ] = 0.1
    max_hold_s: Annotated[
        float,
        Param(
            "s",
            "Overload remedy: a packet queued at one node longer than this is dropped from "
            "the head (fate queue), so EDF never serves only packets too old to arrive.",
            gt=0,
        ),
    ] = 0.5

    @property
    def packet_bits(self) -> int:
        """Bits in a data packet (12000)."""
        return self.packet_bytes * 8

    @property
    def slot_s(self) -> float:
        """TDMA slot: one data packet at the channel rate (1.09 ms)."""
        return self.packet_bits / (self.channel_rate_mbps * 1e6)

    @property
    def packets_per_s(self) -> float:
        """Data packets a target generates per second (166.7 at 2 Mbit/s)."""
        return self.data_rate_mbps * 1e6 / self.packet_bits

    @property
    def packet_interval_s(self) -> float:
        """Time between two data packets of a target (6 ms at 2 Mbit/s)."""
        return 1.0 / self.packets_per_s
