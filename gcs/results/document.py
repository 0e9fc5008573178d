"""The metrics.json document: its layout, and conversion to strict JSON.

Layout (``FORMAT_VERSION`` 1; users' scripts depend on it, so keys are only ever added)::

    {"format_version": 1, "partial": false, "status": "ok", "reasons": [],
     "scenario": {...},
     "seeds": [{"seed": 1, "scalars": {...}, "per_uav": {...}, "window_s": [1000.0, 3000.0],
                "window_mode": "fixed", "window_observed_s": 2000.0, "samples": 3001,
                "targets": [{"target": 0, "position_m": [e, n], "found_s": 812.25,
                             "node": 17}]}, ...],
     "summary": {"coverage": {"mean": ..., "ci95": ..., "per_seed": [...]}, ...},
     "extra": {...}}

``status`` and ``reasons`` (:mod:`gcs.results.status`) say whether the run went as its
scenario says: ``ok``, ``degraded``, ``partial`` or ``failed``, each reason ``{code, detail}``.

NaN and infinities (a metric a seed could not measure) are written as ``null``: strict JSON
has no NaN, and ``json.load`` elsewhere (JavaScript, jq) would choke on Python's ``NaN``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from gcs.metrics.result import SeedMetrics
from gcs.results.stats import Summary, summarise
from gcs.results.status import Reason, reasons_to_json, run_status

__all__ = ["FORMAT_VERSION", "metrics_document", "summary_of", "to_json"]

FORMAT_VERSION = 1


def summary_of(seeds: Sequence[SeedMetrics]) -> dict[str, Summary]:
    """Each scalar metric over the seeds; every seed must have the same metric names."""
    if not seeds:
        return {}
    metric_names = list(seeds[0].scalars)
    for m in seeds[1:]:
        if set(m.scalars) != set(metric_names):
            diff = sorted(set(m.scalars) ^ set(metric_names))
            raise ValueError(f"seed {m.seed} does not have the metrics of the others: {diff}")
    return {name: summarise([m.scalars[name] for m in seeds]) for name in metric_names}


def _seed_entry(m: SeedMetrics) -> dict[str, Any]:
    return {
        "seed": m.seed,
        "scalars": dict(m.scalars),
        "per_uav": {name: values.tolist() for name, values in m.per_uav.items()},
        "window_s": None if m.window is None else list(m.window),
        "window_mode": m.window_mode,
        "window_observed_s": m.window_observed_s,
        "samples": m.samples,
        "targets": [
            {
                "target": f.target,
                "position_m": list(f.position_m),
                "found_s": f.found_s,
                "node": f.node,
            }
            for f in m.targets
        ],
    }


def metrics_document(
    *,
    scenario: Mapping[str, Any],
    seeds: Sequence[SeedMetrics],
    partial: bool,
    extra: Mapping[str, Any] | None,
    reasons: Sequence[Reason] = (),
) -> dict[str, Any]:
    """The metrics.json content as plain data (before NaN conversion)."""
    return {
        "format_version": FORMAT_VERSION,
        "partial": partial,
        "status": run_status(partial, reasons).value,
        "reasons": reasons_to_json(reasons),
        "scenario": dict(scenario),
        "seeds": [_seed_entry(m) for m in seeds],
        "summary": summary_of(seeds),
        "extra": dict(extra or {}),
    }


def _plain(obj: Any) -> Any:
    """Numpy values to Python ones, tuples to lists, non-finite floats to None."""
    if isinstance(obj, Mapping):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return [_plain(v) for v in obj.tolist()]
    if isinstance(obj, np.generic):
        return _plain(obj.item())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def to_json(document: Mapping[str, Any]) -> str:
    """Strict JSON text (``allow_nan=False`` catches anything ``_plain`` missed)."""
    return json.dumps(_plain(document), indent=2, allow_nan=False) + "\n"
