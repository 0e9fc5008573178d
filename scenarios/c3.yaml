# Paper target set C3: one target at [2, 2] km (near the BS); 30 UAVs at 20 m/s, no failures.
extends: defaults.yaml
name: c3
description: "Target set C3, 30 UAVs at 20 m/s, no failures"
targets:
  set: C3
mobility:
  # The BS-connectivity rule behind the paper's figures (BS-CAP's published code): a
  # simulation oracle. The agent's own default, distributed, needs only Hellos (docs/bscap.md).
  connectivity: oracle
