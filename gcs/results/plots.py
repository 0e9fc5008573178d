"""PNG plots of a results folder: coverage against time and the visits heat map.

Drawn on a bare ``matplotlib.figure.Figure`` with the Agg canvas: no pyplot, so no global
figure state and no GUI backend, whatever the user's matplotlib configuration.
"""

from __future__ import annotations

import io
from collections.abc import Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from numpy.typing import NDArray

from gcs.results.geometry import MapGeometry
from gcs.results.table import CoverageTable

__all__ = [
    "PARTIAL_NOTE",
    "coverage_figure",
    "coverage_png",
    "png_bytes",
    "visits_heatmap_figure",
    "visits_heatmap_png",
]

PARTIAL_NOTE = "PARTIAL RUN (stopped early)"
"""Appended to plot titles of a partial run."""

_DPI = 120


def png_bytes(fig: Figure) -> bytes:
    """Render a figure to PNG bytes with the Agg canvas."""
    FigureCanvasAgg(fig)  # attaches itself to fig: savefig renders with Agg
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=_DPI)
    return buf.getvalue()


def _title(text: str, partial: bool) -> str:
    return f"{text}\n{PARTIAL_NOTE}" if partial else text


def coverage_png(
    table: CoverageTable,
    windows: Sequence[tuple[float, float]],
    title: str,
    partial: bool,
) -> bytes:
    """:func:`coverage_figure` as PNG bytes."""
    return png_bytes(coverage_figure(table, windows, title, partial))


def coverage_figure(
    table: CoverageTable,
    windows: Sequence[tuple[float, float]],
    title: str,
    partial: bool,
) -> Figure:
    """Coverage (% of cells scanned since t = 0) against time: seeds thin, mean bold.

    The metric windows are shaded (one per seed with after-targets windows; where they
    overlap the shade is darker); a partial run gets :data:`PARTIAL_NOTE` in its title.
    """
    fig = Figure(figsize=(8.0, 4.5))
    ax = fig.add_subplot()
    alpha = 1.0 if len(windows) <= 1 else max(0.15, 1.0 / len(windows))
    for k, (start, end) in enumerate(windows):
        label = "metric window" if len(windows) == 1 else f"metric windows ({len(windows)})"
        ax.axvspan(
            start,
            end,
            color="0.85" if len(windows) == 1 else "0.6",
            alpha=alpha,
            lw=0,
            zorder=0,
            label=label if k == 0 else "_nolegend_",
        )
    for col in range(len(table.seeds)):
        label = f"seeds ({len(table.seeds)})" if col == 0 else "_nolegend_"  # one entry for all
        ax.plot(
            table.times_s, table.percent[:, col], lw=0.6, alpha=0.5, color="tab:blue", label=label
        )
    if len(table.times_s):
        ax.plot(table.times_s, table.mean, lw=2.2, color="black", label="mean")
    else:
        ax.text(0.5, 0.5, "no samples", ha="center", va="center", transform=ax.transAxes)
    ax.set_xlabel("simulated time (s)")
    ax.set_ylabel("cells scanned since t = 0 (%)")
    ax.set_ylim(0.0, 100.0)
    ax.grid(True, lw=0.3)
    if ax.get_legend_handles_labels()[0]:  # nothing to list for a run with no samples
        ax.legend(loc="lower right", fontsize="small")
    ax.set_title(_title(title, partial), fontsize="medium")
    fig.tight_layout()
    return fig


def visits_heatmap_png(
    visits: NDArray[np.float64], geometry: MapGeometry, title: str, label: str, partial: bool
) -> bytes:
    """:func:`visits_heatmap_figure` as PNG bytes."""
    return png_bytes(visits_heatmap_figure(visits, geometry, title, label, partial))


def visits_heatmap_figure(
    visits: NDArray[np.float64], geometry: MapGeometry, title: str, label: str, partial: bool
) -> Figure:
    """Heat map of scans per cell, ``visits[iy, ix]``; origin SW, east right, north up, metres.

    The BS is a white square, targets are red stars; the colour bar is labelled ``label``.
    """
    ny, nx = visits.shape
    extent = (0.0, nx * geometry.cell_m, 0.0, ny * geometry.cell_m)
    fig = Figure(figsize=(7.0, 6.0))
    ax = fig.add_subplot()
    image = ax.imshow(
        visits, origin="lower", extent=extent, cmap="viridis", interpolation="nearest"
    )
    fig.colorbar(image, ax=ax, label=label)
    ax.plot(*geometry.bs, marker="s", ms=9, mfc="white", mec="red", mew=1.5, ls="", label="BS")
    if geometry.targets:
        e, n = zip(*geometry.targets, strict=True)
        ax.plot(e, n, marker="*", ms=14, mfc="red", mec="white", ls="", label="targets")
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_aspect("equal")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.legend(loc="upper right", fontsize="small")
    ax.set_title(_title(title, partial), fontsize="medium")
    fig.tight_layout()
    return fig
