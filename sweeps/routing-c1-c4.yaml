# The routing comparison of issue 12 (docs/measurements.md): the five schemes on C1 and C4
# with 30 and 50 UAVs at 20 m/s, at 1, 2 and 3.5 Mbit/s, seeds 1-5: 300 runs of 3000
# simulated seconds. The 2 Mbit/s study comes first, so a sweep stopped part way has the
# Relay and ConCov tables of issue 11 (2 Mbit/s) before the rest; rerun to resume.
#   gcs sweep sweeps/routing-c1-c4.yaml --out results/routing-c1-c4
name: routing-c1-c4
description: "Five schemes, C1/C4, 30/50 UAVs, 20 m/s, 1/2/3.5 Mbit/s, 5 seeds"
schemes: [tc-pipe, pipe, aodv, relay, concov-pipe]
seeds: {count: 5, first: 1}
vary:
  swarm.uavs: [30, 50]
studies:
  - name: at-2Mbps
    scenarios: [../scenarios/c1.yaml, ../scenarios/c4.yaml]
    rates_mbps: [2.0]
  - name: other-rates
    scenarios: [../scenarios/c1.yaml, ../scenarios/c4.yaml]
    rates_mbps: [1.0, 3.5]
