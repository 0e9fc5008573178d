# Paper target set C6: three targets at [1, 1.5], [3, 2], [5, 1.5] km (near row); 30 UAVs at 20 m/s, no failures.
extends: defaults.yaml
name: c6
description: "Target set C6, 30 UAVs at 20 m/s, no failures"
targets:
  set: C6
mobility:
  # The BS-connectivity rule behind the paper's figures (BS-CAP's published code): a
  # simulation oracle. The agent's own default, distributed, needs only Hellos (docs/bscap.md).
  connectivity: oracle
