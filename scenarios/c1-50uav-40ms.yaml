# Target set C1, 50 UAVs at 40 m/s.
extends: c1.yaml
name: c1-50uav-40ms
description: "Target set C1, 50 UAVs at 40 m/s"
swarm:
  uavs: 50
  speed_mps: 40
