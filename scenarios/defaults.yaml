# Scenario defaults: every parameter, with its unit and valid range.
# The paper's setting: target set C1, 30 UAVs at 20 m/s, TC-Pipe, no failures.
# Scenario files say `extends: defaults.yaml` and override only what differs.
# Generated from uav_agent/config/schema.py by `python -m uav_agent.config`;
# to change a default, edit the schema and regenerate (a test checks they agree).
# Inline comments: [unit] range ('-' = dimensionless).

# Scenario name, used for results folders; non-empty.
name: defaults
# Free text describing the scenario.
description: ''

# The map, the base station, the radio range and the geographic home of the local frame.
world:
  # Map extent east-west (paper: 6 km).
  width_m: 6000.0  # [m] in (0, 1000000]
  # Map extent south-north (paper: 6 km).
  height_m: 6000.0  # [m] in (0, 1000000]
  # Side of a square grid cell (pheromone, waypoints, coverage); must divide the map.
  cell_m: 100.0  # [m] in (0, 1000000]
  # Base station (east, north); airborne and static (paper: bottom centre).
  bs_position_m: [3000.0, 200.0]  # [m] each in [0, 1000000]
  # Base station altitude above the local frame's zero.
  bs_altitude_m: 300.0  # [m] in [0, 1000000]
  # Radio range R: unit disk, line of sight, no fading (paper: 1 km).
  radio_range_m: 1000.0  # [m] in (0, 1000000]
  # Latitude of the map's south-west corner (MAVLink boundary only). Default: the Black Rock
  # Desert playa, Nevada, flat and open.
  origin_lat_deg: 40.77  # [deg] in (-90, 90)
  # Longitude of the map's south-west corner.
  origin_lon_deg: -119.24  # [deg] in [-180, 180]
  # Altitude above mean sea level of the local frame's zero.
  origin_alt_m: 1190.0  # [m] in [-500, 1000000]

# The UAVs: number, constant airspeed and altitude, launch area, turn performance.
swarm:
  # Number of UAVs, BS not included (paper: 30 or 50); at most 255, as each is a MAVLink system
  # id (1..255), in the engine's vehicle models as in `gcs run`.
  uavs: 30  # [-] in [1, 1000000000]
  # Constant airspeed of every UAV (paper: 20 or 40 m/s); ArduPlane's AIRSPEED_CRUISE range.
  speed_mps: 20.0  # [m/s] in [5, 100]
  # Constant flight altitude above the local frame's zero.
  altitude_m: 300.0  # [m] in (0, 10000]
  # Centre (east, north) of the launch box, near the BS.
  launch_center_m: [3000.0, 300.0]  # [m] each in [0, 1000000]
  # Half width (east, north) of the launch box; positions are uniform in it.
  launch_half_extent_m: [200.0, 200.0]  # [m] each in [0, 1000000]
  # Bank limit of a coordinated turn; turn rate = g tan(bank) / v (45 is conservative).
  max_bank_deg: 60.0  # [deg] in [1, 80]
  # How fast the bank follows the guidance's demand (ArduPlane-class: 90). BS-CAP's point-mass
  # UAVs turn at once: 100000 stands for that (docs/bscap.md).
  roll_rate_deg_s: 90.0  # [deg/s] in [1, 100000]
  # Period of the L1 lateral guidance (ArduPlane's NAVL1_PERIOD, default 17); shorter tracks a
  # new heading more tightly.
  l1_period_s: 17.0  # [s] in [1, 60]
  # Radius of the circle a target UAV or a relay loiters on (at most 32767: ArduPilot's
  # WP_LOITER_RAD, which the vehicle takes it as, is 16-bit).
  loiter_radius_m: 100.0  # [m] in (0, 32767]

# Where the targets are: a named set of the paper or explicit positions (not both).
targets:
  # Named target set C1-C6 of the paper, or null to use positions_m.
  set: C1  # [-] one of C1, C2, C3, C4, C5, C6 or null
  # Explicit target (east, north) positions; only when set is null.
  positions_m: []  # [m] each in [0, 1000000]

# Node failures: a fixed fraction of UAVs each stop (no radio, no telemetry) once.
failures:
  # Fraction of UAVs that fail (paper: 0, 0.2 or 0.3).
  fraction: 0.0  # [-] in [0, 1]
  # Failure times are uniform in [window_start_s, window_end_s].
  window_start_s: 1000.0  # [s] in [0, 86400]
  # End of the failure-time window.
  window_end_s: 3000.0  # [s] in [0, 86400]

# Simulated duration, the metrics window, the physics step and the random seed.
run:
  # Simulated time: 1000 s to find the targets + 2000 s measured.
  duration_s: 3000.0  # [s] in [0.001, 86400]
  # Start of the metrics window.
  metrics_start_s: 1000.0  # [s] in [0, 86400]
  # End of the metrics window; at most duration_s.
  metrics_end_s: 3000.0  # [s] in [0.001, 86400]
  # Window of the swarm metrics (Cv, F, Vf, degree, BS-connected, components): fixed =
  # [metrics_start_s, metrics_end_s); after-targets = the metrics_end_s - metrics_start_s
  # seconds from when the last target is found, cut at the run's end (a target never found: no
  # window, those metrics null; no targets: fixed). Routing metrics always use the fixed window.
  metrics_window: fixed  # [-] one of fixed, after-targets
  # Time step of the fixed-wing point-mass integration (L1 guidance holds a loiter to 1 cm at
  # 0.2 s and 40 m/s).
  physics_dt_s: 0.2  # [s] in [0.001, 1]
  # Seed of the run; every random stream derives from it.
  seed: 1  # [-] in [0, 4294967295]
  # Runs per point for a batch: seeds seed .. seed + repetitions - 1 (paper: 30).
  repetitions: 30  # [-] in [1, 1000000000]

# BS-CAP (repel pheromone + connectivity), ConCov and random-waypoint parameters.
mobility:
  # Mobility model; auto = the routing scheme's own (concov for concov-pipe, bs-cap otherwise).
  # Read Scenario.mobility_model for the model in effect.
  model: auto  # [-] one of auto, bs-cap, concov, random-waypoint
  # Pheromone evaporation E per update (paper: 0.006).
  evaporation: 0.006  # [-] in [0, 1]
  # Pheromone diffusion D per update (paper: 0.006).
  diffusion: 0.006  # [-] in [0, 1]
  # Period of the evaporation/diffusion update.
  pheromone_period_s: 1.0  # [s] in [0.001, 86400]
  # Value a cell of a UAV's map is set to when it enters it.
  pheromone_deposit: 1.0  # [-] in (0, 1]
  # patch: Hellos carry the patch_cells x patch_cells cells around the sender (paper);
  # whole-map: the whole map (BS-CAP's published code).
  merge: patch  # [-] one of patch, whole-map
  # Side of the pheromone patch in a Hello; odd.
  patch_cells: 5  # [cells] in [1, 1000000000]
  # whole-map: bits per cell of the shared map, 6 (the Hello's code) or 8 or 16 (the wide share;
  # BS-CAP's code shares full precision, and 6-bit floors hide cells visited over about 11
  # minutes earlier).
  map_share_bits: 6  # [bits] in [6, 16]
  # Connectivity weight: alpha(deg) = deg / beta for deg <= beta.
  beta: 1.5  # [-] in (0, 3]
  # A neighbour within this fraction of R of a candidate counts 1 towards its degree; the weight
  # then falls linearly to 0 at R.
  degree_full_weight_fraction: 0.6  # [-] in (0, 1)
  # Candidate waypoints are this many cells away.
  candidate_step_cells: 2  # [cells] in [1, 1000000000]
  # Candidate directions relative to the current heading sector, clockwise.
  candidate_turns_deg: [-90.0, -45.0, 0.0, 45.0, 90.0]  # [deg] each in [-180, 180]
  # A new waypoint is chosen within this distance of the current one.
  acceptance_radius_m: 50.0  # [m] in (0, 1000000]
  # How often the agent asks its mobility model where to fly.
  control_period_s: 1.0  # [s] in [0.001, 10]
  # A go-to commands the autopilot's guided target this far beyond the waypoint, so that an
  # ArduPlane (which circles a guided target) flies through the waypoint.
  aim_beyond_m: 500.0  # [m] in [0, 1000000]
  # A waypoint left behind within this distance also counts as reached (a fixed wing at its bank
  # limit cannot always pass within the acceptance radius).
  pass_radius_m: 250.0  # [m] in (0, 1000000]
  # Within this distance of the map edge (and at start) the least-pheromone of all eight
  # directions is taken.
  edge_margin_m: 40.0  # [m] in [0, 1000000]
  # Whether UAVs insert avoidance waypoints around close neighbours.
  avoidance_enabled: true  # [-] true or false
  # Avoid when a neighbour's predicted position comes this close.
  avoidance_distance_m: 280.0  # [m] in [0, 1000000]
  # How far ahead own and neighbour positions are predicted.
  avoidance_lookahead_s: 1.0  # [s] in [0, 86400]
  # Avoidance waypoint offset away from the neighbour.
  avoidance_away_m: 60.0  # [m] in (0, 1000000]
  # Avoidance waypoint offset along the own heading.
  avoidance_forward_m: 60.0  # [m] in [0, 1000000]
  # sideways: the away offset across the own heading only (a fixed wing cannot back off); away:
  # the whole vector away from the neighbour, as BS-CAP's published code.
  avoidance_push: sideways  # [-] one of sideways, away
  # A waypoint also counts as reached when the position predicted this far ahead is within the
  # acceptance radius (BS-CAP's published code: 1 s; 0: the current position only).
  acceptance_lookahead_s: 0.0  # [s] in [0, 10]
  # BS-CAP: a UAV with no route at all heads for the BS instead of taking the unmasked best
  # score.
  return_to_bs_without_route: false  # [-] true or false
  # BS-CAP's BS-connectivity rule: oracle = the published rule on the global graph of every
  # UAV's next waypoint (ground truth, a simulation device; the paper's numbers come from it),
  # distributed = planned hop counts from the UAV's own Hellos, gossip = the published test on
  # the next waypoints the UAV has heard of (relayed planned-points shares), one-hop = the
  # earlier local rule.
  connectivity: distributed  # [-] one of oracle, distributed, gossip, one-hop
  # Distributed rule: a candidate counts as BS-connected within this fraction of R of a counted
  # planned point (its Hello-borne knowledge is up to a Hello old; < 1 keeps a margin for what
  # moved since). 0.92 came closest to the oracle (docs/bscap.md).
  planned_range_fraction: 0.92  # [-] in (0, 1]
  # ConCov: weight of cohesion; 1 - omega weighs exploration + separation (paper: 0.5).
  concov_omega: 0.5  # [-] in [0, 1]
  # ConCov: compass directions the exploration term compares.
  concov_explore_directions: 16  # [-] in [1, 1000000000]
  # ConCov: distances along each direction at which the own pheromone map is read.
  concov_explore_ranges_m: [200.0, 400.0, 600.0]  # [m] each in (0, 1000000]
  # ConCov: bonus x cos(direction - heading) added to a direction's novelty (in [0, 1]), so a
  # UAV holds its line over uniform ground.
  concov_explore_persistence: 0.2  # [-] in [0, 1000000000]
  # ConCov: sensing-overlap distance; neighbours closer than this repel.
  concov_separation_m: 400.0  # [m] in (0, 1000000]
  # ConCov: push of a neighbour at distance 0 (falls linearly to 0).
  concov_separation_gain: 1.0  # [-] in [0, 1000000000]
  # ConCov: the map edges repel within this distance.
  concov_edge_range_m: 200.0  # [m] in (0, 1000000]
  # ConCov: push of an edge at distance 0 (falls linearly to 0).
  concov_edge_gain: 2.0  # [-] in [0, 1000000000]
  # ConCov: cohesion toward the lowest-hop neighbour starts when it is this fraction of R away,
  # rising linearly to concov_cohesion_gain at R.
  concov_cohesion_on_fraction: 0.8  # [-] in (0, 1)
  # ConCov: cohesion also acts when that link's predicted lifetime is below this (0: distance
  # only).
  concov_cohesion_llt_s: 5.0  # [s] in [0, 86400]
  # ConCov: cohesion at the range limit (or a link lifetime of 0).
  concov_cohesion_gain: 1.0  # [-] in [0, 1000000000]
  # ConCov: the waypoint is this far along the resultant force.
  concov_lookahead_m: 200.0  # [m] in (0, 1000000]

# The periodic Hello every UAV and the BS broadcast (neighbours, pheromone, hop count).
hello:
  # Hello period (BS-CAP's published setting).
  period_s: 2.0  # [s] in [0.001, 86400]
  # Each interval is period_s + U(-jitter_s, +jitter_s); < period_s.
  jitter_s: 0.2  # [s] in [0, 86400]
  # A neighbour is dropped after this many missed periods.
  missed_periods: 2  # [-] in [1, 1000000000]
  # Extra silence allowed before the drop, so a late jittered Hello is no false drop.
  expiry_grace_s: 0.2  # [s] in [0, 86400]
  # Largest hop count to the BS a Hello announces (4-bit field); more = none.
  max_hop_count: 15  # [hops] in [1, 254]
  # A route to the BS lapses when no newer BS sequence number arrived for this many Hello
  # periods (plus the jitter). 3 flaps on chains deeper than 4 hops.
  route_timeout_periods: 4  # [-] in [1, 1000000000]
  # A UAV whose next waypoint or planned hop count changed sends an extra (triggered) Hello, at
  # least this long after its previous Hello; 0 turns triggered Hellos off.
  triggered_gap_s: 0.5  # [s] in [0, 86400]
  # BS-CAP's distributed rule: a neighbour's planned route counts only if it rests on a BS
  # sequence number at most this many behind the freshest known (0: the freshest).
  planned_seq_slack: 0  # [-] in [0, 1000000000]

# Route discovery, route cost, pipe maintenance and topology control (paper eqs. 1-4).
routing:
  # Routing scheme: aodv, pipe, tc-pipe, relay or concov-pipe.
  scheme: tc-pipe  # [-] one of aodv, pipe, tc-pipe, relay, concov-pipe
  # Route cost weight of HC_R / HC_min; w1 + w2 = 1.
  w1: 0.5  # [-] in [0, 1]
  # Route cost weight of IL_R / (IL_min + alpha IL_R).
  w2: 0.5  # [-] in [0, 1]
  # Scaling of IL_R in the denominator of the IL cost term.
  alpha: 0.3  # [-] in (0, 1000000000]
  # Only routes with HC_R <= HC_min + hc_slack are considered.
  hc_slack: 3  # [hops] in [0, 1000000000]
  # The pipe is the route's nodes and their neighbours within this.
  pipe_hops: 2  # [hops] in [0, 1000000000]
  # Period of the BS's Notify_Source with the pipe topology.
  notify_period_s: 2.0  # [s] in [0.001, 86400]
  # The source collects RREPs this long after the first; > bs_answer_window_s.
  rrep_window_s: 0.5  # [s] in [0.001, 86400]
  # The BS answers every distinct RREQ copy arriving this long after the first.
  bs_answer_window_s: 0.1  # [s] in [0, 86400]
  # RFC 3561 NODE_TRAVERSAL_TIME. The wait for an RREP after attempt k of a discovery is
  # NET_TRAVERSAL_TIME x 2^k, NET_TRAVERSAL_TIME = 2 x this x net_diameter_hops.
  node_traversal_time_s: 0.04  # [s] in [0.001, 86400]
  # RFC 3561 NET_DIAMETER: the most hops an RREQ travels (RFC: 35; 15 spans the map at 1 km
  # range with detours).
  net_diameter_hops: 15  # [hops] in [1, 1000000000]
  # RREQ retries before a discovery is given up (RFC 3561: 2).
  rreq_retries: 2  # [-] in [0, 1000000000]
  # Wait after a discovery is given up before the next one (RFC 3561: none; a continuous flow
  # always has data to send).
  discovery_holdoff_s: 0.0  # [s] in [0, 86400]
  # Pipe: a UAV forwards an RREQ only if it is less than this much farther from the BS than the
  # node it heard it from (0: strictly closer).
  rreq_distance_slack_m: 250.0  # [m] in [0, 1000000]
  # Lifetime of an (origin, RREQ id) entry for duplicate suppression.
  rreq_cache_s: 6.0  # [s] in [0.001, 86400]
  # A pipe search weighs at most this many routes, fewest hops first (a dense pipe holds far
  # more within the hop slack).
  max_pipe_routes: 64  # [routes] in [1, 1000000000]
  # TC-Pipe Th: a route node with <= Th other neighbours announces a mask.
  tc_threshold: 2  # [-] in [0, 1000000000]
  # Mask side L = factor * R; the mask is 2L x L (paper: L = R).
  mask_range_factor: 1.0  # [-] in (0, 1000000000]
  # Link lifetime when relative velocity is near zero.
  llt_cap_s: 300.0  # [s] in [0.001, 86400]
  # En_th: under the Pipe schemes and Relay nodes at or below it neither forward RREQs nor stay
  # on routes (AODV, the baseline, has no energy rule).
  en_th_pct: 20.0  # [%] in [0, 100]
  # delta_e = factor * per-second drain in level flight (paper: twice).
  delta_e_factor: 2.0  # [-] in [0, 1000000000]
  # Relay: a relay circles its own position at this x v^2 / (g tan max_bank), the smallest
  # radius the plane holds steadily ...
  relay_radius_factor: 1.1  # [-] in (1, 1000000000]
  # Relay: ... and at least this many cells.
  relay_min_radius_cells: 0.5  # [cells] in [0, 1000000000]
  # Relay: joining its circle from the centre, a plane gets max(r, 2 r_min) + this much flight
  # from it (fw_sim: up to 1.5 s at 15-40 m/s).
  relay_settle_lag_s: 1.6  # [s] in [0, 86400]
  # Relay: a new relay circles through its position, tangent to its track; it gets r + this much
  # flight from the centre (fw_sim: up to 1.03 s at 15-40 m/s).
  relay_tangent_lag_s: 1.1  # [s] in [0, 86400]
  # Relay: a route link must stay this much inside R while both ends loiter (centre distance +
  # both reaches <= R - margin).
  relay_link_margin_m: 50.0  # [m] in [0, 1000000]
  # Relay: a relay that carried none of its flow's data for this long leaves the role (a RERR
  # does not release it; a lost route neighbour or low energy does).
  relay_hold_s: 30.0  # [s] in [0.001, 86400]

# Channel, data traffic and the demand-based distributed TDMA MAC.
radio:
  # Channel bit rate.
  channel_rate_mbps: 11.0  # [Mbit/s] in (0, 1000000000]
  # Data packet size (paper: 1.5 kB).
  packet_bytes: 1500  # [B] in [1, 1000000000]
  # Data packet time to live; queued past it = dropped, lost.
  ttl_s: 3.0  # [s] in [0.001, 86400]
  # Constant bit rate per target (paper studies 1 - 3.5).
  data_rate_mbps: 2.0  # [Mbit/s] in (0, 1000000000]
  # MAC queue capacity (paper: large); TTL bounds it first.
  queue_limit_packets: 10000  # [packets] in [1, 1000000000]
  # Nodes within this many hops share slots; reused beyond.
  interference_hops: 2  # [hops] in [1, 1000000000]
  # Slots per frame a node keeps for control traffic.
  min_control_slots: 1  # [-] in [0, 1000000000]
  # Retransmissions of an unacknowledged unicast before a link break.
  mac_retry_limit: 3  # [-] in [0, 1000000000]
  # TDMA frame: slots are shared out once a frame, and a packet crosses at most one hop a frame
  # (so delay is quantised to this per hop).
  mac_frame_s: 0.1  # [s] in [0.001, 1]
  # Overload remedy: a packet queued at one node longer than this is dropped from the head (fate
  # queue), so EDF never serves only packets too old to arrive.
  max_hold_s: 0.5  # [s] in [0.001, 86400]

# Battery model, in percent (decision: the paper gives no numbers).
energy:
  # Initial battery levels are uniform in [min, max].
  initial_min_pct: 60.0  # [%] in [0, 100]
  # Upper end of the initial battery level range.
  initial_max_pct: 100.0  # [%] in [0, 100]
  # Drain independent of speed (avionics, motor at zero thrust).
  idle_drain_pct_per_s: 0.01  # [%/s] in [0, 1000000000]
  # Extra drain per m/s of airspeed, i.e. per metre flown.
  speed_drain_pct_per_m: 0.00025  # [%/m] in [0, 1000000000]
  # Extra drain per unit of excess load factor 1 / cos(bank) - 1.
  bank_drain_pct_per_s: 0.005  # [%/s] in [0, 1000000000]
  # Drain per megabit of data transmitted (control traffic is negligible).
  tx_drain_pct_per_mbit: 2.5e-05  # [%/Mbit] in [0, 1000000000]
  # Whether a UAV below En_th flies back to the BS (and leaves routes under Pipe).
  return_to_bs: false  # [-] true or false
