# Paper target set C5: three targets at [1, 4], [3.6, 2.5], [5, 4.8] km (spread); 30 UAVs at 20 m/s, no failures.
extends: defaults.yaml
name: c5
description: "Target set C5, 30 UAVs at 20 m/s, no failures"
targets:
  set: C5
