"""``SwarmMetricsRecorder``: ground-truth coverage and connectivity metrics, fed by an engine.

Sans-IO and deterministic: the engine calls :meth:`~SwarmMetricsRecorder.on_sample` with the
simulated time and the true positions; nothing here reads a clock or draws a random number.
:meth:`~SwarmMetricsRecorder.result` may be called at any time (a run stopped early still
gets its metrics) and does not change the recorder.

Time weighting (see :mod:`gcs.metrics.window`): a sample holds until the next one. The last
sample has no successor yet, so ``result()`` lets it hold for the previous sample interval;
a lone sample has no interval and carries no time weight.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gcs.metrics import names
from gcs.metrics.connectivity import ConnectivityAccumulator, connectivity_snapshot
from gcs.metrics.coverage import ScanCounter, jain_index
from gcs.metrics.result import SeedMetrics
from gcs.metrics.window import MetricWindow
from uav_agent.config import Scenario
from uav_agent.mobility.grid import Grid

__all__ = ["SwarmMetricsRecorder"]


@dataclass(frozen=True, slots=True, eq=False)
class _Sample:
    """The latest sample, kept until the next one fixes its time weight."""

    t: float
    positions: NDArray[np.float64]
    alive: NDArray[np.bool_]


class SwarmMetricsRecorder:
    """Coverage (Cv, F, Vf, coverage curve) and connectivity metrics of one seed's run.

    Args:
        grid: the map and its cells.
        bs_position: the BS (east, north), metres; a static node of the unit-disk graph.
        radio_range: R, metres; nodes within R (``<=``) are linked.
        window: the metric window ``(start_s, end_s)``, half-open.
        n_uavs: number of UAVs; every sample has one row per UAV.
        seed: the run's seed, copied into the result.
    """

    def __init__(
        self,
        grid: Grid,
        bs_position: tuple[float, float],
        radio_range: float,
        window: tuple[float, float] = (1000.0, 3000.0),
        *,
        n_uavs: int,
        seed: int = 0,
    ) -> None:
        if n_uavs < 0:
            raise ValueError(f"n_uavs must be >= 0, got {n_uavs}")
        if not (math.isfinite(radio_range) and radio_range > 0):
            raise ValueError(f"radio_range must be finite and > 0, got {radio_range}")
        self._grid = grid
        self._bs = (float(bs_position[0]), float(bs_position[1]))
        self._range = float(radio_range)
        self._window = MetricWindow(float(window[0]), float(window[1]))
        self._n = n_uavs
        self._seed = seed
        self._scans = ScanCounter(grid, n_uavs)
        self._links = ConnectivityAccumulator(n_uavs)
        self._pending: _Sample | None = None
        self._last_interval_s: float | None = None
        self._window_samples = 0
        self._times: list[float] = []
        self._curve: list[float] = []

    @classmethod
    def from_scenario(cls, scenario: Scenario, seed: int | None = None) -> SwarmMetricsRecorder:
        """A recorder for a scenario: its map, BS, R, metric window and number of UAVs."""
        w = scenario.world
        return cls(
            Grid(w.width_m, w.height_m, w.cell_m),
            w.bs_position_m,
            w.radio_range_m,
            (scenario.run.metrics_start_s, scenario.run.metrics_end_s),
            n_uavs=scenario.swarm.uavs,
            seed=scenario.run.seed if seed is None else seed,
        )

    @property
    def window(self) -> MetricWindow:
        """The metric window."""
        return self._window

    def on_sample(self, t: float, positions: ArrayLike, alive: ArrayLike) -> None:
        """Record the true state at simulated time ``t`` (seconds, strictly increasing).

        Args:
            t: simulated time of the sample.
            positions: ``(n_uavs, 2)`` east/north metres; rows of dead UAVs are ignored.
            alive: ``(n_uavs,)`` bool; a dead UAV neither scans nor is a graph node.
        """
        t = float(t)
        pos, live = self._checked(t, positions, alive)
        if self._pending is not None:
            self._last_interval_s = t - self._pending.t
            self._add_links(self._links, self._pending, t)
        in_window = self._window.contains(t)
        self._window_samples += int(in_window)
        self._scans.update(pos, live, in_window)
        self._times.append(t)
        self._curve.append(self._scans.covered_percent)
        self._pending = _Sample(t, pos, live)

    def result(self) -> SeedMetrics:
        """The metrics so far (the whole run once the last sample is in)."""
        links = self._links.copy()
        if self._pending is not None and self._last_interval_s is not None:
            held_until = self._pending.t + self._last_interval_s
            self._add_links(links, self._pending, held_until)
        visits_window = self._scans.window_counts
        scalars = self._scan_scalars(visits_window)
        scalars[names.NODE_DEGREE] = links.node_degree
        scalars[names.BS_CONNECTED] = links.bs_connected_percent
        scalars[names.COMPONENTS] = links.components
        return SeedMetrics(
            seed=self._seed,
            scalars=scalars,
            coverage_curve=(
                np.asarray(self._times, dtype=np.float64),
                np.asarray(self._curve, dtype=np.float64),
            ),
            visits_run=self._scans.run_counts,
            visits_window=visits_window,
            per_uav={names.BS_CONNECTED: links.bs_connected_per_uav},
            window=(self._window.start_s, self._window.end_s),
            window_observed_s=links.total_s,
            samples=len(self._times),
        )

    # -- internals ----------------------------------------------------------------------------

    def _scan_scalars(self, visits_window: NDArray[np.int64]) -> dict[str, float]:
        if self._window_samples == 0:
            # Not "0 % covered": nothing was measured (the run stopped before the window).
            nan = math.nan
            return {names.COVERAGE: nan, names.FAIRNESS: nan, names.VISIT_FREQUENCY: nan}
        return {
            names.COVERAGE: 100.0 * int(np.count_nonzero(visits_window)) / visits_window.size,
            names.FAIRNESS: jain_index(visits_window),
            names.VISIT_FREQUENCY: float(visits_window.sum()) / visits_window.size,
        }

    def _add_links(self, acc: ConnectivityAccumulator, sample: _Sample, until: float) -> None:
        weight = self._window.overlap(sample.t, until)
        # Only samples that hold inside the window need a graph: skips the first 1000 s.
        if weight > 0:
            acc.add(
                connectivity_snapshot(sample.positions, sample.alive, self._bs, self._range), weight
            )

    def _checked(
        self, t: float, positions: ArrayLike, alive: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        if not math.isfinite(t):
            raise ValueError(f"sample time must be finite, got {t}")
        if self._pending is not None and not t > self._pending.t:
            raise ValueError(f"sample times must increase: {t} after {self._pending.t}")
        pos = np.array(positions, dtype=np.float64)  # a copy: the engine may reuse its buffer
        live = np.array(alive)
        if pos.shape != (self._n, 2):
            raise ValueError(f"positions must have shape ({self._n}, 2), got {pos.shape}")
        if live.shape != (self._n,) or live.dtype != np.bool_:
            raise ValueError(f"alive must be bool of shape ({self._n},), got {live.dtype}")
        if not np.isfinite(pos[live]).all():
            raise ValueError(f"non-finite position of an alive UAV at t={t}")
        return pos, live
