"""Ground-truth connectivity of one sample, and its time-weighted accumulation.

The definitions of the BS-CAP authors' simulator (checked against its code): every second,
the unit-disk graph (an edge when distance <= R) over the alive UAVs' current positions.

- connected to the BS: the UAV lies in the BS's component of that graph with the BS added
  (a static node at the BS position);
- components: connected components of the UAV-only graph (the BS is not a node);
- degree: a UAV's neighbours in the UAV-only graph (the BS is not counted).

Dead UAVs are not nodes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gcs.spatial import components, pairs_within

__all__ = ["ConnectivityAccumulator", "ConnectivitySnapshot", "connectivity_snapshot"]


@dataclass(frozen=True, slots=True, eq=False)
class ConnectivitySnapshot:
    """Connectivity of one sample.

    Attributes:
        degree: per UAV, alive UAVs within R (the BS not counted); 0 for a dead UAV.
        connected: per UAV, alive and with a multi-hop path to the BS.
        alive: per UAV, the alive mask of the sample.
        n_components: connected components of the UAV-only graph (0 with no UAV alive).
    """

    degree: NDArray[np.int64]
    connected: NDArray[np.bool_]
    alive: NDArray[np.bool_]
    n_components: int


def connectivity_snapshot(
    positions: NDArray[np.float64],
    alive: NDArray[np.bool_],
    bs_position: tuple[float, float],
    radio_range: float,
) -> ConnectivitySnapshot:
    """The connectivity of the alive UAVs and the BS at one sample."""
    n = len(positions)
    uav_idx = np.flatnonzero(alive)
    m = len(uav_idx)
    # Nodes 0 .. m-1 are the alive UAVs in index order, node m is the BS.
    nodes = np.empty((m + 1, 2), dtype=np.float64)
    nodes[:m] = positions[uav_idx]
    nodes[m] = bs_position
    i, j = pairs_within(nodes, radio_range)
    # Pairs are i < j, so the BS (node m) is only ever j: the UAV-only graph drops those.
    to_bs = j == m
    ui, uj = i[~to_bs], j[~to_bs]
    node_degree = np.bincount(ui, minlength=m) + np.bincount(uj, minlength=m)
    labels = components(m, ui, uj)
    degree = np.zeros(n, dtype=np.int64)
    degree[uav_idx] = node_degree
    # The BS joins every UAV component it touches: those are the BS-connected UAVs.
    bs_component = np.zeros(max(m, 1), dtype=np.bool_)
    bs_component[labels[i[to_bs]]] = True
    connected = np.zeros(n, dtype=np.bool_)
    connected[uav_idx] = bs_component[labels]
    return ConnectivitySnapshot(
        degree=degree,
        connected=connected,
        alive=alive.copy(),
        n_components=int(labels.max()) + 1 if m else 0,
    )


class ConnectivityAccumulator:
    """Time-weighted sums of snapshots; each snapshot weighs the seconds it holds in the window.

    Node degree and BS-connectivity are pooled over (alive UAV, time): a UAV counts only while
    alive, and every alive UAV-second weighs the same. Components are averaged over time.
    """

    def __init__(self, n_uavs: int) -> None:
        self.total_s = 0.0
        self._degree_uav_s = 0.0
        self._alive_uav_s = 0.0
        self._components_s = 0.0
        self._alive_s = np.zeros(n_uavs, dtype=np.float64)
        self._connected_s = np.zeros(n_uavs, dtype=np.float64)

    def copy(self) -> ConnectivityAccumulator:
        """An independent copy (``result()`` adds the last sample to a copy, not to self)."""
        other = ConnectivityAccumulator(len(self._alive_s))
        other.total_s = self.total_s
        other._degree_uav_s = self._degree_uav_s
        other._alive_uav_s = self._alive_uav_s
        other._components_s = self._components_s
        other._alive_s = self._alive_s.copy()
        other._connected_s = self._connected_s.copy()
        return other

    def add(self, snap: ConnectivitySnapshot, weight_s: float) -> None:
        """Add a snapshot that holds for ``weight_s`` seconds of the window."""
        self.total_s += weight_s
        self._degree_uav_s += weight_s * float(snap.degree.sum())
        self._alive_uav_s += weight_s * float(np.count_nonzero(snap.alive))
        self._components_s += weight_s * snap.n_components
        self._alive_s += weight_s * snap.alive
        self._connected_s += weight_s * snap.connected

    @property
    def node_degree(self) -> float:
        """Mean degree over alive UAV-time; NaN with no alive UAV in the window."""
        return _ratio(self._degree_uav_s, self._alive_uav_s)

    @property
    def bs_connected_percent(self) -> float:
        """Percent of alive UAV-time with a path to the BS; NaN with no alive UAV-time."""
        return 100.0 * _ratio(float(self._connected_s.sum()), self._alive_uav_s)

    @property
    def bs_connected_per_uav(self) -> NDArray[np.float64]:
        """Per UAV, percent of its alive time in the window connected to the BS (NaN if none)."""
        out = np.full(len(self._alive_s), math.nan)
        seen = self._alive_s > 0
        out[seen] = 100.0 * self._connected_s[seen] / self._alive_s[seen]
        return out

    @property
    def components(self) -> float:
        """Time-mean number of components of the UAV-only graph; NaN with no time in the
        window."""
        return _ratio(self._components_s, self.total_s)


def _ratio(num: float, den: float) -> float:
    return num / den if den > 0 else math.nan
