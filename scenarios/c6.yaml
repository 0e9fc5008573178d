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
  # The rest of BS-CAP's published simulator, which the paper's figures come from (each was
  # measured against a port of it: docs/bscap.md): whole maps shared at full precision, the
  # avoidance push along the whole away vector, and replanning from the position 1 s ahead.
  merge: whole-map
  map_share_bits: 16
  avoidance_push: away
  acceptance_lookahead_s: 1.0
swarm:
  # L1 guidance tuned as on a small fixed wing (ArduPlane's NAVL1_PERIOD; its default of 17 s
  # is conservative, and small airframes fly tighter: ArduPilot's 3D-plane SITL model uses 7).
  # BS-CAP's 200 m waypoint steps need tracking this tight to keep the swarm in reach of the
  # BS as the authors' point-mass UAVs do (docs/bscap.md, "The airframe").
  l1_period_s: 12.0
