# Target set C4, 50 UAVs at 40 m/s.
extends: c4.yaml
name: c4-50uav-40ms
description: "Target set C4, 50 UAVs at 40 m/s"
swarm:
  uavs: 50
  speed_mps: 40
