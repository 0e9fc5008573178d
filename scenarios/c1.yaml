# Paper target set C1: one target at [1.5, 5] km (far, north-west); 30 UAVs at 20 m/s, no failures.
extends: defaults.yaml
name: c1
description: "Target set C1, 30 UAVs at 20 m/s, no failures"
targets:
  set: C1
mobility:
  # The BS-connectivity rule behind the paper's figures (BS-CAP's published code): a
  # simulation oracle. The agent's own default, distributed, needs only Hellos (docs/bscap.md).
  connectivity: oracle
