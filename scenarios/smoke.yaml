# Quick check that everything runs end to end: 10 UAVs, one target 1.4 km from the BS, 600 s.
extends: defaults.yaml
name: smoke
description: "Smoke test: 10 UAVs at 20 m/s, one explicit target, 600 s"
swarm:
  uavs: 10
targets:
  set: null                  # explicit positions instead of a paper set
  positions_m: [[2500, 1500]]
run:
  duration_s: 600
  metrics_start_s: 200
  metrics_end_s: 600
  repetitions: 1
