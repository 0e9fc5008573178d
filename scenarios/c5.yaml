# Paper target set C5: three targets at [1, 4], [3.6, 2.5], [5, 4.8] km (spread); 30 UAVs at 20 m/s, no failures.
extends: defaults.yaml
name: c5
description: "Target set C5, 30 UAVs at 20 m/s, no failures"
targets:
  set: C5
mobility:
  # The BS-connectivity rule behind the paper's figures (BS-CAP's published code): a
  # simulation oracle. The agent's own default, distributed, needs only Hellos (docs/bscap.md).
  connectivity: oracle
