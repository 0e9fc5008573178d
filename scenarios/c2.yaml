# Paper target set C2: one target at [4, 4] km; 30 UAVs at 20 m/s, no failures.
extends: defaults.yaml
name: c2
description: "Target set C2, 30 UAVs at 20 m/s, no failures"
targets:
  set: C2
mobility:
  # The BS-connectivity rule behind the paper's figures (BS-CAP's published code): a
  # simulation oracle. The agent's own default, distributed, needs only Hellos (docs/bscap.md).
  connectivity: oracle
