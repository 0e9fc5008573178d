"""``SeedMetrics``: everything one seed's run measured, as the results writer consumes it."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["SeedMetrics", "TargetFinding"]


@dataclass(frozen=True, slots=True)
class TargetFinding:
    """When one target was first found, and by whom.

    Attributes:
        target: the target's index in the scenario's target list (from 0).
        position_m: the target (east, north), metres.
        found_s: the time of the first ``target_found`` record for it; NaN if never found.
        node: the UAV that found it first; None if never found.
    """

    target: int
    position_m: tuple[float, float]
    found_s: float
    node: int | None


@dataclass(frozen=True, slots=True, eq=False)
class SeedMetrics:
    """The metrics of one seed (``eq=False``: arrays have no single truth value).

    Attributes:
        seed: the run's seed.
        scalars: metric name -> value (units in docs/results.md); NaN where a metric had
            nothing to measure (e.g. the run stopped before the window). Routing metrics are
            added with :meth:`with_scalars`.
        coverage_curve: ``(times_s, percent)``: at each sample, percent of cells scanned
            since t = 0.
        visits_run: scans per cell over the whole run, ``(ny, nx)`` int, indexed ``[iy, ix]``.
        visits_window: scans per cell at sample times in the window, ``(ny, nx)`` int.
        per_uav: metric name -> ``(n_uavs,)`` float array, e.g. ``"bs_connected"`` percent
            per UAV (NaN for a UAV never alive in the window).
        window: the swarm metrics' window ``(start_s, end_s)``, half-open; None when the
            window never opened (``after-targets`` with a target never found).
        window_observed_s: seconds of the window the samples covered (the full window length
            for a complete run, less for a run stopped early; 0 with no window).
        samples: number of samples recorded.
        window_mode: ``"fixed"`` or ``"after-targets"`` (``run.metrics_window``).
        targets: when each of the scenario's targets was found (empty without targets).
    """

    seed: int
    scalars: dict[str, float]
    coverage_curve: tuple[NDArray[np.float64], NDArray[np.float64]]
    visits_run: NDArray[np.int64]
    visits_window: NDArray[np.int64]
    per_uav: dict[str, NDArray[np.float64]]
    window: tuple[float, float] | None
    window_observed_s: float
    samples: int
    window_mode: str = "fixed"
    targets: tuple[TargetFinding, ...] = ()

    def with_scalars(
        self,
        scalars: Mapping[str, float],
        per_uav: Mapping[str, NDArray[np.float64]] | None = None,
    ) -> SeedMetrics:
        """A copy with more metrics (e.g. the routing metrics) added; names must be new."""
        clash = sorted(set(scalars) & set(self.scalars))
        clash += sorted(set(per_uav or {}) & set(self.per_uav))
        if clash:
            raise ValueError(f"SeedMetrics already has metrics named {clash}")
        return dataclasses.replace(
            self,
            scalars={**self.scalars, **{k: float(v) for k, v in scalars.items()}},
            per_uav={**self.per_uav, **dict(per_uav or {})},
        )
