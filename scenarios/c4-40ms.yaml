# Target set C4, 30 UAVs at 40 m/s.
extends: c4.yaml
name: c4-40ms
description: "Target set C4, 30 UAVs at 40 m/s"
swarm:
  speed_mps: 40
