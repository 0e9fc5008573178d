"""The engine's stand-in for the radio: a frame reaches exactly the live nodes within R.

Ground truth lives here, and only here (with the metrics): the true positions at the time of
sending gate delivery. The unit-disk links are found with the spatial hash, once per instant
at which anything is sent, and receivers are visited in node order so a run is reproducible.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from gcs.spatial import pairs_within


def adjacency(
    positions: npt.NDArray[np.float64], alive: npt.NDArray[np.bool_], radius: float
) -> list[list[int]]:
    """For each node, the live nodes within ``radius`` of it, ascending (empty when dead)."""
    n = len(positions)
    i, j = pairs_within(positions, radius, alive)
    out: list[list[int]] = [[] for _ in range(n)]
    # pairs come sorted by (i, j); adding both directions then sorting keeps node order.
    for a, b in zip(i.tolist(), j.tolist(), strict=True):
        out[a].append(b)
        out[b].append(a)
    for lst in out:
        lst.sort()
    return out
