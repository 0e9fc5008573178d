# The paper's whole evaluation (docs/sweeps.md): six target sets x 30/50 UAVs x 20/40 m/s x
# five schemes x four data rates, plus the failure study (20 and 30 % of the UAVs failing in
# [1000, 3000] s, on C1 and C4 at 30 UAVs, 20 m/s), 30 seeds each.
# 560 points, 16,800 runs of 3000 simulated seconds.
#   gcs sweep sweeps/paper.yaml --out results/paper
name: paper
description: "The paper's evaluation: C1-C6 x 30/50 UAVs x 20/40 m/s, and the failure study"
schemes: [tc-pipe, pipe, aodv, relay, concov-pipe]
# The paper studies 1 - 3.5 Mbit/s; four rates keep the sweep near the issue's 15,000 runs
# (add 1.5 and 2.5 for a finer PDR curve: +50 % runs).
rates_mbps: [1.0, 2.0, 3.0, 3.5]
seeds: {count: 30, first: 1}
studies:
  - name: targets
    scenarios:
      - ../scenarios/c1.yaml
      - ../scenarios/c2.yaml
      - ../scenarios/c3.yaml
      - ../scenarios/c4.yaml
      - ../scenarios/c5.yaml
      - ../scenarios/c6.yaml
    vary:
      swarm.uavs: [30, 50]
      swarm.speed_mps: [20, 40]
  - name: failures
    scenarios:
      - ../scenarios/c1-fail20.yaml
      - ../scenarios/c1-fail30.yaml
      - ../scenarios/c4-fail20.yaml
      - ../scenarios/c4-fail30.yaml
