"""The SITL side of an agent: the lockstep protocol and the per-phase driver of a node."""
