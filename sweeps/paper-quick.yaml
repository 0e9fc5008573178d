# Every figure of the paper's evaluation with one seed and 1500-s runs (docs/sweeps.md): a check
# that the whole pipeline works, not a measurement (no confidence intervals with one seed, and
# a 500-s window instead of 2000 s). The near target sets C3 (one target) and C6 (three) are
# found well inside 1000 s, so every routing figure has flows; the far sets (C1, C4) often
# are not by 1500 s. 50 runs.
#   gcs sweep sweeps/paper-quick.yaml --out results/paper-quick
name: paper-quick
description: "Every figure's points, one seed, 1500-s runs: a check in under an hour on 2 cores"
schemes: [tc-pipe, pipe, aodv, relay, concov-pipe]
seeds: {count: 1, first: 1}
set:
  run.duration_s: 1500
  run.metrics_end_s: 1500
studies:
  # PDR against data rate, and the route and coverage bars of the paper's main setting:
  # 30 UAVs at 20 m/s.
  - name: rates
    scenarios:
      - ../scenarios/c3.yaml
      - ../scenarios/c6.yaml
    rates_mbps: [1.0, 2.0, 3.5]
  # The denser, faster swarm: 50 UAVs at 40 m/s, at 2 Mbit/s.
  - name: settings
    scenarios:
      - {file: ../scenarios/c3.yaml, set: {swarm.uavs: 50, swarm.speed_mps: 40}}
      - {file: ../scenarios/c6.yaml, set: {swarm.uavs: 50, swarm.speed_mps: 40}}
    rates_mbps: [2.0]
  # The failure study at 2 Mbit/s: 20 and 30 % of the UAVs fail, every failure inside the
  # shortened run ([1000, 1500] s).
  - name: failures
    scenarios:
      - {file: ../scenarios/c6.yaml, set: {name: c6-fail20, failures.fraction: 0.2}}
      - {file: ../scenarios/c6.yaml, set: {name: c6-fail30, failures.fraction: 0.3}}
    rates_mbps: [2.0]
    set:
      failures.window_end_s: 1500
