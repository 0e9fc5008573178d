# Paper target set C4: three targets at [1, 4.5], [3, 5], [5, 4.5] km (far row); 30 UAVs at 20 m/s, no failures.
extends: defaults.yaml
name: c4
description: "Target set C4, 30 UAVs at 20 m/s, no failures"
targets:
  set: C4
mobility:
  # The BS-connectivity rule behind the paper's figures (BS-CAP's published code): a
  # simulation oracle. The agent's own default, distributed, needs only Hellos (docs/bscap.md).
  connectivity: oracle
