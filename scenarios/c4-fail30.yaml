# Target set C4, 30 UAVs at 20 m/s, 30 % of UAVs fail in [1000, 3000] s.
extends: c4.yaml
name: c4-fail30
description: "Target set C4, 30 UAVs at 20 m/s, 30 % of UAVs fail in [1000, 3000] s"
failures:
  fraction: 0.3
