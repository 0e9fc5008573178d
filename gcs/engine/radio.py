"""The engine's stand-in for the radio: a frame reaches exactly the live nodes within R.

Ground truth lives here, and only here (with the metrics): the true positions at the time of
sending gate delivery. The live nodes are binned once per sending instant into a grid of
cells of size R (``gcs.spatial.SpatialIndex``) and each frame's receivers are read from the
9 cells around its sender, in node order so a run is reproducible.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from gcs.spatial import SpatialIndex


class RangeGate:
    """Who hears a frame sent now: built from the true positions of this instant."""

    def __init__(
        self, positions: npt.NDArray[np.float64], alive: npt.NDArray[np.bool_], radius: float
    ) -> None:
        self._positions = positions
        self._index = SpatialIndex(positions, radius, alive)

    def receivers(self, sender: int) -> list[int]:
        """The live nodes other than ``sender`` within R of it, ascending."""
        idx: list[int] = self._index.query(self._positions[sender]).tolist()
        return [k for k in idx if k != sender]
