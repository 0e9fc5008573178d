# A small SITL run for a first try and the end-to-end tests: 5 UAVs, three targets 0.5-0.8 km from
# the BS (a route of one or two hops), 300 s. `gcs run scenarios/sitl-small.yaml`.
extends: defaults.yaml
name: sitl-small
description: "SITL first run: 5 UAVs at 20 m/s, three targets near the BS, 300 s"
swarm:
  uavs: 5
targets:
  set: null
  positions_m: [[3400, 550], [2950, 850], [2700, 800]]
radio:
  data_rate_mbps: 1.0
run:
  duration_s: 300
  metrics_start_s: 0
  metrics_end_s: 300
  repetitions: 1
