# Target set C1, 30 UAVs at 40 m/s.
extends: c1.yaml
name: c1-40ms
description: "Target set C1, 30 UAVs at 40 m/s"
swarm:
  speed_mps: 40
