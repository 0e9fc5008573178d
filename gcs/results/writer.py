"""Write a results folder: metrics.json, coverage.csv, targets.csv, visits.npz, two PNGs.

With routing results also flows.csv (per seed and flow) and route_map.png (a snapshot).

Every file is written atomically (:mod:`gcs.results.atomic`), and metrics.json last: if it
is there, the rest of the folder is from the same write. A partial run (stopped early) writes
the same files, with ``"partial": true`` and a note in the plot titles.
"""

from __future__ import annotations

import io
import logging
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gcs.metrics.result import SeedMetrics
from gcs.metrics.routing import FlowRow
from gcs.results.atomic import atomic_write_bytes, atomic_write_text
from gcs.results.document import metrics_document, to_json
from gcs.results.flows import flows_csv
from gcs.results.geometry import MapGeometry, map_geometry
from gcs.results.plots import coverage_png, visits_heatmap_png
from gcs.results.routing_plots import route_map_png, validate_snapshot
from gcs.results.status import Reason
from gcs.results.table import coverage_table
from gcs.results.targets import targets_csv

__all__ = [
    "COVERAGE_CSV",
    "COVERAGE_PNG",
    "FLOWS_CSV",
    "METRICS_JSON",
    "ROUTE_MAP_PNG",
    "TARGETS_CSV",
    "VISITS_HEATMAP_PNG",
    "VISITS_NPZ",
    "write_results",
]

logger = logging.getLogger(__name__)

METRICS_JSON = "metrics.json"
COVERAGE_CSV = "coverage.csv"
VISITS_NPZ = "visits.npz"
COVERAGE_PNG = "coverage.png"
VISITS_HEATMAP_PNG = "visits_heatmap.png"
FLOWS_CSV = "flows.csv"
ROUTE_MAP_PNG = "route_map.png"
TARGETS_CSV = "targets.csv"


def write_results(
    out_dir: str | Path,
    *,
    scenario: Mapping[str, Any],
    seeds: Sequence[SeedMetrics],
    partial: bool,
    extra: Mapping[str, Any] | None = None,
    flows: Sequence[tuple[int, Sequence[FlowRow]]] | None = None,
    snapshot: Mapping[str, Any] | None = None,
    reasons: Sequence[Reason] = (),
) -> Path:
    """Write the results of a run's seeds to ``out_dir`` (created if needed).

    Args:
        out_dir: the results folder.
        scenario: the resolved scenario as plain data (``scenario_to_dict``).
        seeds: one :class:`SeedMetrics` per seed, distinct seed numbers; may be empty for a
            run stopped before any sample.
        partial: the run was stopped early; recorded in metrics.json and the plot titles.
        extra: more plain data for metrics.json's ``extra`` key (command line, versions...).
        flows: ``(seed, flow rows)`` pairs; written to flows.csv only when given.
        snapshot: a route map snapshot (schema: :mod:`gcs.results.routing_plots`); drawn to
            route_map.png only when given.
        reasons: what went wrong (:mod:`gcs.results.status`); metrics.json's ``status`` is
            the worst of them (``ok`` without any, at least ``partial`` for a partial run).

    Returns:
        The results folder.
    """
    out = Path(out_dir)
    seed_numbers = [m.seed for m in seeds]
    if len(set(seed_numbers)) != len(seed_numbers):
        raise ValueError(f"duplicate seed numbers: {seed_numbers}")
    # Build the document first: it validates the seeds before any file is touched.
    document = metrics_document(
        scenario=scenario, seeds=seeds, partial=partial, extra=extra, reasons=reasons
    )
    flows_text = flows_csv(flows) if flows is not None else None
    if snapshot is not None:
        validate_snapshot(snapshot)
    out.mkdir(parents=True, exist_ok=True)

    table = coverage_table(seeds)
    atomic_write_text(out / COVERAGE_CSV, table.to_csv())
    atomic_write_text(out / TARGETS_CSV, targets_csv(seeds))
    atomic_write_bytes(out / VISITS_NPZ, _visits_npz(seeds))

    geometry = map_geometry(scenario)
    name = geometry.name or "run"
    # One shaded span per distinct window (after-targets windows differ between seeds).
    windows = sorted({m.window for m in seeds if m.window is not None})
    plural = "s" if len(seeds) != 1 else ""
    title = f"{name}: coverage against time ({len(seeds)} seed{plural})"
    atomic_write_bytes(out / COVERAGE_PNG, coverage_png(table, windows, title, partial))
    atomic_write_bytes(
        out / VISITS_HEATMAP_PNG,
        visits_heatmap_png(
            _mean_visits(seeds, geometry),
            geometry,
            f"{name}: scans per cell over the run, mean of {len(seeds)} seed{plural}",
            "scans per cell (mean over seeds)",
            partial,
        ),
    )

    if flows_text is not None:
        atomic_write_text(out / FLOWS_CSV, flows_text)
    if snapshot is not None:
        title = f"{name}: active routes, pipes and masks"
        atomic_write_bytes(out / ROUTE_MAP_PNG, route_map_png(snapshot, geometry, title, partial))

    atomic_write_text(out / METRICS_JSON, to_json(document))
    logger.info("results (%d seeds%s) written to %s", len(seeds), ", partial" * partial, out)
    return out


def _mean_visits(seeds: Sequence[SeedMetrics], geometry: MapGeometry) -> NDArray[np.float64]:
    """Mean over seeds of the whole-run visits (zeros of the map's shape with no seed)."""
    if not seeds:
        return np.zeros(geometry.shape, dtype=np.float64)
    stacked = np.stack([m.visits_run for m in seeds]).astype(np.float64)
    return np.asarray(stacked.mean(axis=0), dtype=np.float64)


def _visits_npz(seeds: Sequence[SeedMetrics]) -> bytes:
    """Per-seed visit counts: ``seeds`` (k,), ``run`` and ``window`` (k, ny, nx)."""
    buf = io.BytesIO()
    if seeds:
        run = np.stack([m.visits_run for m in seeds])
        window = np.stack([m.visits_window for m in seeds])
    else:
        run = window = np.zeros((0, 0, 0), dtype=np.int64)
    np.savez_compressed(
        buf, seeds=np.asarray([m.seed for m in seeds], dtype=np.int64), run=run, window=window
    )
    return buf.getvalue()
