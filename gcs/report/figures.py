"""The report's figures as PNG bytes, drawn like the grid's plots (bare Agg figures).

PDR against the rate and the bars reuse :mod:`gcs.results.routing_plots` (its points:
``{"scheme", "rate_mbps", "summary": {metric: {"mean", "ci95"}}}``, the series label as the
scheme). Coverage against time and the failure study are drawn here. Every figure is a
function of its arguments only, and Agg writes no time stamp, so the same sweep gives the
same bytes.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from numpy.typing import NDArray

from gcs.report.aggregate import Cell
from gcs.results.plots import png_bytes
from gcs.results.routing_plots import (
    COLOURS,
    BarPanel,
    metric_bars_figure,
    pdr_vs_rate_figure,
)

__all__ = [
    "COVERAGE_PANELS",
    "FAILURE_PANELS",
    "ROUTING_PANELS",
    "Curve",
    "bars_png",
    "coverage_time_png",
    "failure_png",
    "pdr_png",
]

ROUTING_PANELS: tuple[BarPanel, ...] = (
    ("route_length", "route length (hops)", False),
    ("route_breaks", "Rb (route breaks per flow)", False),
    ("route_up_time", "Ru (%)", True),
)
COVERAGE_PANELS: tuple[BarPanel, ...] = (
    ("coverage", "Cv (% of cells scanned)", True),
    ("fairness", "F (Jain's index of scans per cell)", False),
)
FAILURE_PANELS: tuple[BarPanel, ...] = (
    ("pdr", "PDR (%)", True),
    ("route_up_time", "Ru (%)", True),
    ("route_breaks", "Rb (route breaks per flow)", False),
    ("coverage", "Cv (%)", True),
)

Curve = tuple[str, NDArray[np.float64], NDArray[np.float64]]
"""A labelled line: (series label, times in s, percent)."""


def pdr_png(points: Sequence[Mapping[str, Any]], title: str) -> bytes:
    """Mean PDR against the rate per series with 95 % CI bars (the grid's figure)."""
    return png_bytes(pdr_vs_rate_figure(points, title))


def bars_png(points: Sequence[Mapping[str, Any]], panels: Sequence[BarPanel], title: str) -> bytes:
    """One panel of bars (a bar per series, a group per rate, 95 % CI) per metric."""
    return png_bytes(metric_bars_figure(points, panels, title))


def coverage_time_png(curves: Sequence[Curve], colours: Mapping[str, int], title: str) -> bytes:
    """Coverage (% of cells scanned since t = 0) against time, one line per series.

    ``colours`` maps a series to its index in :data:`COLOURS`, so a scheme keeps its colour
    across the report's figures.
    """
    fig = Figure(figsize=(8.0, 4.5))
    ax = fig.add_subplot()
    for label, times, percent in curves:
        ax.plot(times, percent, lw=1.8, color=_colour(colours, label), label=label)
    ax.set_xlabel("simulated time (s)")
    ax.set_ylabel("cells scanned since t = 0 (%)")
    ax.set_ylim(0.0, 100.0)
    ax.grid(True, lw=0.3)
    ax.legend(loc="lower right", fontsize="small")
    ax.set_title(title, fontsize="medium")
    fig.tight_layout()
    return png_bytes(fig)


def failure_png(
    series: Mapping[str, Mapping[float, Mapping[str, Cell]]],
    colours: Mapping[str, int],
    title: str,
) -> bytes:
    """The failure study: each of :data:`FAILURE_PANELS` against the failing fraction (%).

    ``series``: label -> failure fraction -> metric -> its cell; a line per series with
    95 % CI error bars, a NaN mean left out.
    """
    fig = Figure(figsize=(10.0, 7.5))
    ticks = sorted({f * 100.0 for by_fraction in series.values() for f in by_fraction})
    for i, (metric, label, percent) in enumerate(FAILURE_PANELS):
        ax = fig.add_subplot(2, 2, i + 1)
        drawn = False
        for name, by_fraction in series.items():
            pts = [
                (fraction * 100.0, cells[metric])
                for fraction, cells in sorted(by_fraction.items())
                if metric in cells and math.isfinite(cells[metric].mean)
            ]
            if not pts:
                continue
            drawn = True
            ax.errorbar(
                [x for x, _ in pts],
                [c.mean for _, c in pts],
                yerr=[c.ci95 if math.isfinite(c.ci95) else 0.0 for _, c in pts],
                marker="o", capsize=4, lw=1.8, color=_colour(colours, name), label=name,
            )  # fmt: skip
        ax.set_xticks(ticks, [f"{t:g}" for t in ticks])
        ax.set_xlabel("UAVs failing (%)")
        ax.set_ylabel(label)
        if percent:
            ax.set_ylim(0.0, 105.0)
        ax.grid(True, lw=0.3)
        if drawn:
            ax.legend(loc="best", fontsize="x-small")
        else:
            ax.text(0.5, 0.5, "no data", ha="center", va="center", transform=ax.transAxes)
    fig.suptitle(title, fontsize="medium")
    fig.tight_layout()
    return png_bytes(fig)


def _colour(colours: Mapping[str, int], label: str) -> str:
    return COLOURS[colours.get(label, 0) % len(COLOURS)]
