# Target set C1, 50 UAVs at 20 m/s.
extends: c1.yaml
name: c1-50uav
description: "Target set C1, 50 UAVs at 20 m/s"
swarm:
  uavs: 50
