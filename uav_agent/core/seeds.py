"""How a run's seed becomes every node's generator: one rule for the engine and SITL."""

from __future__ import annotations

import numpy as np


def node_seeds(
    seed: int, uavs: int
) -> tuple[np.random.SeedSequence, np.random.SeedSequence, list[np.random.SeedSequence]]:
    """The run's seed sequences: the world's, the BS's, then UAV 1..n's (``uavs + 2``
    children of ``SeedSequence(seed)``, in that order)."""
    world_seq, bs_seq, *agent_seqs = np.random.SeedSequence(seed).spawn(uavs + 2)
    return world_seq, bs_seq, agent_seqs
