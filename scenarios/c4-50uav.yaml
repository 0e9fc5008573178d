# Target set C4, 50 UAVs at 20 m/s.
extends: c4.yaml
name: c4-50uav
description: "Target set C4, 50 UAVs at 20 m/s"
swarm:
  uavs: 50
