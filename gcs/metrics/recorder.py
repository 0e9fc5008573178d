"""``SwarmMetricsRecorder``: ground-truth coverage and connectivity metrics, fed by an engine.

Sans-IO and deterministic: the engine calls :meth:`~SwarmMetricsRecorder.on_sample` with the
simulated time, the true positions and which UAVs are searching, and
:meth:`~SwarmMetricsRecorder.on_target_found` (or :meth:`~SwarmMetricsRecorder.take_records`)
when a target is found; nothing here reads a clock or draws a random number.
:meth:`~SwarmMetricsRecorder.result` may be called at any time (a run stopped early still
gets its metrics) and does not change the recorder.

The window is applied in :meth:`~SwarmMetricsRecorder.result`, not while sampling: with
``after-targets`` it starts when the last target is found, which a SITL ground station may
learn from a report a little after the sample of that instant. So the recorder keeps the
scan log and the positions of the samples a window can still use, and builds the graphs of
the samples inside the window at the end (the same work as building them as they come).

Time weighting (see :mod:`gcs.metrics.window`): a sample holds until the next one. The last
sample has no successor yet, so ``result()`` lets it hold for the previous sample interval;
a lone sample has no interval and carries no time weight.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gcs.metrics import names
from gcs.metrics.connectivity import ConnectivityAccumulator, connectivity_snapshot
from gcs.metrics.coverage import ScanLog, jain_index
from gcs.metrics.result import SeedMetrics, TargetFinding
from gcs.metrics.window import MetricWindow
from uav_agent.config import Scenario
from uav_agent.config.sections import MetricsWindow
from uav_agent.core.io import Record
from uav_agent.mobility.grid import Grid

__all__ = ["COVERAGE_TIME_PERCENT", "SwarmMetricsRecorder"]

log = logging.getLogger(__name__)

COVERAGE_TIME_PERCENT = 90.0
"""``coverage_time_90``: the first sample at which this percentage of cells is scanned."""


class SwarmMetricsRecorder:
    """Coverage (Cv, F, Vf, coverage curve), connectivity and target-found metrics of a seed.

    Args:
        grid: the map and its cells.
        bs_position: the BS (east, north), metres; a static node of the unit-disk graph.
        radio_range: R, metres; nodes within R (``<=``) are linked.
        window: the fixed metric window ``(start_s, end_s)``, half-open; with
            ``after-targets`` only its length counts.
        n_uavs: number of UAVs; every sample has one row per UAV.
        seed: the run's seed, copied into the result.
        window_mode: ``fixed`` or ``after-targets`` (:class:`MetricsWindow`).
        target_positions: the scenario's targets (east, north), metres; index = target id.
        run_end_s: the run's planned end; an ``after-targets`` window is cut there.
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
        window_mode: MetricsWindow | str = MetricsWindow.FIXED,
        target_positions: Sequence[tuple[float, float]] = (),
        run_end_s: float | None = None,
    ) -> None:
        if n_uavs < 0:
            raise ValueError(f"n_uavs must be >= 0, got {n_uavs}")
        if not (math.isfinite(radio_range) and radio_range > 0):
            raise ValueError(f"radio_range must be finite and > 0, got {radio_range}")
        self._grid = grid
        self._bs = (float(bs_position[0]), float(bs_position[1]))
        self._range = float(radio_range)
        self._window = MetricWindow(float(window[0]), float(window[1]))
        self._mode = MetricsWindow(window_mode)
        self._targets = tuple((float(e), float(n)) for e, n in target_positions)
        self._run_end = None if run_end_s is None else float(run_end_s)
        self._n = n_uavs
        self._seed = seed
        self._scans = ScanLog(grid, n_uavs)
        self._found: dict[int, tuple[float, int]] = {}
        self._times: list[float] = []
        self._curve: list[float] = []
        # Per sample, its positions and alive mask; None once no window can use it.
        self._states: list[tuple[NDArray[np.float64], NDArray[np.bool_]] | None] = []
        self._prunes = self._mode is MetricsWindow.FIXED or not self._targets

    @classmethod
    def from_scenario(cls, scenario: Scenario, seed: int | None = None) -> SwarmMetricsRecorder:
        """A recorder for a scenario: map, BS, R, metric window and mode, UAVs, targets."""
        w = scenario.world
        return cls(
            Grid(w.width_m, w.height_m, w.cell_m),
            w.bs_position_m,
            w.radio_range_m,
            (scenario.run.metrics_start_s, scenario.run.metrics_end_s),
            n_uavs=scenario.swarm.uavs,
            seed=scenario.run.seed if seed is None else seed,
            window_mode=scenario.run.metrics_window,
            target_positions=scenario.target_positions,
            run_end_s=scenario.run.duration_s,
        )

    @property
    def window(self) -> MetricWindow:
        """The configured (fixed) window; :meth:`metric_window` is the one the metrics use."""
        return self._window

    def metric_window(self) -> MetricWindow | None:
        """The window the swarm metrics cover, as far as is known now.

        ``fixed`` (or a scenario without targets): the configured window. ``after-targets``:
        from the first finding of the last target to that plus the configured length, cut
        at ``run_end_s``; None while a target is not found (and so for good if it never is).
        """
        if self._mode is MetricsWindow.FIXED or not self._targets:
            return self._window
        if len(self._found) < len(self._targets):
            return None
        start = max(t for t, _ in self._found.values())
        end = start + self._window.length_s
        if self._run_end is not None:
            end = min(end, self._run_end)
        return MetricWindow(start, end) if start < end else None

    def on_sample(
        self,
        t: float,
        positions: ArrayLike,
        alive: ArrayLike,
        searching: ArrayLike | None = None,
    ) -> None:
        """Record the true state at simulated time ``t`` (seconds, strictly increasing).

        Args:
            t: simulated time of the sample.
            positions: ``(n_uavs, 2)`` east/north metres; rows of dead UAVs are ignored.
            alive: ``(n_uavs,)`` bool; a dead UAV neither scans nor is a graph node.
            searching: ``(n_uavs,)`` bool, the UAVs in the search role: only they scan.
                None: every alive UAV scans (a caller that knows no roles).
        """
        t = float(t)
        pos, live, search = self._checked(t, positions, alive, searching)
        if self._prunes and self._states and t <= self._window.start_s:
            # The previous sample holds until t, before the window: no weight, ever.
            self._states[-1] = None
        self._scans.update(pos, live, search)
        self._times.append(t)
        self._curve.append(self._scans.covered_percent)
        keep = not (self._prunes and t >= self._window.end_s)
        self._states.append((pos, live) if keep else None)

    def on_target_found(self, t: float, target: int, node: int) -> None:
        """Target ``target`` was found at ``t`` by UAV ``node``; the earliest finding counts."""
        if not 0 <= target < len(self._targets):
            log.warning("target_found of unknown target %r (node %d) ignored", target, node)
            return
        known = self._found.get(target)
        if known is None or (t, node) < known:
            self._found[target] = (float(t), int(node))

    def take_records(self, records: Iterable[Record]) -> None:
        """Take the ``target_found`` records among ``records`` (again is harmless)."""
        for rec in records:
            if rec.kind == "target_found":
                target = rec.details.get("target")
                if isinstance(target, int):
                    self.on_target_found(rec.time_s, target, rec.node_id)

    def result(self) -> SeedMetrics:
        """The metrics so far (the whole run once the last sample is in)."""
        times = np.asarray(self._times, dtype=np.float64)
        window = self.metric_window()
        links = ConnectivityAccumulator(self._n)
        if window is not None and times.size:
            inside = window.contains_each(times)
            visits_window = self._scans.counts(inside)
            window_samples = int(np.count_nonzero(inside))
            self._add_links(links, window, times)
        else:
            visits_window = np.zeros(self._grid.shape, dtype=np.int64)
            window_samples = 0
        scalars = self._scan_scalars(visits_window, window_samples)
        scalars[names.NODE_DEGREE] = links.node_degree
        scalars[names.BS_CONNECTED] = links.bs_connected_percent
        scalars[names.COMPONENTS] = links.components
        scalars[names.COVERAGE_TIME_90] = self._coverage_time(times)
        findings = self._findings()
        scalars.update(_target_scalars(findings))
        return SeedMetrics(
            seed=self._seed,
            scalars=scalars,
            coverage_curve=(times, np.asarray(self._curve, dtype=np.float64)),
            visits_run=self._scans.counts(),
            visits_window=visits_window,
            per_uav={names.BS_CONNECTED: links.bs_connected_per_uav},
            window=None if window is None else (window.start_s, window.end_s),
            window_observed_s=links.total_s,
            samples=len(self._times),
            window_mode=str(self._mode),
            targets=findings,
        )

    # -- internals ----------------------------------------------------------------------------

    def _scan_scalars(
        self, visits_window: NDArray[np.int64], window_samples: int
    ) -> dict[str, float]:
        if window_samples == 0:
            # Not "0 % covered": nothing was measured (the run stopped before the window, or
            # the window never opened).
            nan = math.nan
            return {names.COVERAGE: nan, names.FAIRNESS: nan, names.VISIT_FREQUENCY: nan}
        return {
            names.COVERAGE: 100.0 * int(np.count_nonzero(visits_window)) / visits_window.size,
            names.FAIRNESS: jain_index(visits_window),
            names.VISIT_FREQUENCY: float(visits_window.sum()) / visits_window.size,
        }

    def _add_links(
        self, acc: ConnectivityAccumulator, window: MetricWindow, times: NDArray[np.float64]
    ) -> None:
        """The graphs of the samples that hold inside the window, each by its seconds there."""
        held_until = np.empty_like(times)
        held_until[:-1] = times[1:]
        # The last sample holds for the previous interval; a lone one for nothing.
        held_until[-1] = times[-1] + (times[-1] - times[-2] if times.size > 1 else 0.0)
        weights = window.overlaps(times, held_until)
        for k in np.flatnonzero(weights > 0).tolist():
            state = self._states[k]
            if state is None:  # pragma: no cover - pruning keeps every sample with weight
                raise AssertionError(f"sample {k} was pruned but weighs in the window")
            pos, live = state
            acc.add(connectivity_snapshot(pos, live, self._bs, self._range), float(weights[k]))

    def _coverage_time(self, times: NDArray[np.float64]) -> float:
        reached = np.flatnonzero(np.asarray(self._curve) >= COVERAGE_TIME_PERCENT - 1e-9)
        return float(times[reached[0]]) if reached.size else math.nan

    def _findings(self) -> tuple[TargetFinding, ...]:
        out = []
        for k, position in enumerate(self._targets):
            found = self._found.get(k)
            if found is None:
                out.append(TargetFinding(k, position, math.nan, None))
            else:
                out.append(TargetFinding(k, position, found[0], found[1]))
        return tuple(out)

    def _checked(
        self, t: float, positions: ArrayLike, alive: ArrayLike, searching: ArrayLike | None
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_] | None]:
        if not math.isfinite(t):
            raise ValueError(f"sample time must be finite, got {t}")
        if self._times and not t > self._times[-1]:
            raise ValueError(f"sample times must increase: {t} after {self._times[-1]}")
        pos = np.array(positions, dtype=np.float64)  # a copy: the engine may reuse its buffer
        live = np.array(alive)
        if pos.shape != (self._n, 2):
            raise ValueError(f"positions must have shape ({self._n}, 2), got {pos.shape}")
        if live.shape != (self._n,) or live.dtype != np.bool_:
            raise ValueError(f"alive must be bool of shape ({self._n},), got {live.dtype}")
        search = None
        if searching is not None:
            search = np.asarray(searching)
            if search.shape != (self._n,) or search.dtype != np.bool_:
                raise ValueError(
                    f"searching must be bool of shape ({self._n},), got {search.dtype}"
                )
        if not np.isfinite(pos[live]).all():
            raise ValueError(f"non-finite position of an alive UAV at t={t}")
        return pos, live, search


def _target_scalars(findings: Sequence[TargetFinding]) -> dict[str, float]:
    """targets_found, target_found_last / _mean (NaN unless all found), target_found_<k>."""
    times = [f.found_s for f in findings]
    found = [t for t in times if math.isfinite(t)]
    every = bool(times) and len(found) == len(times)
    out = {
        names.TARGETS_FOUND: float(len(found)),
        names.TARGET_FOUND_LAST: max(found) if every else math.nan,
        names.TARGET_FOUND_MEAN: sum(found) / len(found) if every else math.nan,
    }
    for f in findings:
        out[names.target_found_name(f.target)] = f.found_s
    return out
