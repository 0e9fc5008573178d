"""Routing plots: a route map snapshot, PDR against data rate, Rb and Ru bars per scheme.

Drawn like :mod:`gcs.results.plots` on bare Agg figures (no pyplot). The grid plots take the
points of grid.json (``{"scheme", "rate_mbps", "summary": {metric: {"mean", "ci95", ...}}}``);
a missing metric or a ``null``/NaN mean is left out of the plot, a missing CI draws no bar.

The snapshot schema (what the engine writes; :func:`validate_snapshot` checks it)::

    {"t": 1500.0,
     "positions": {"0": [3000.0, 200.0], "7": [2400.0, 1800.0], ...},   # "0" is the BS
     "routes": {"7": [7, 3, 0]},           # flow id -> active route, source first, BS last
     "pipes": {"7": [7, 3, 5, 0]},         # flow id -> the pipe's node ids
     "masks": [{"cell": [24, 18], "orientation": "east-west",
                "half_long": 10, "half_short": 5}],
     "targets": [[2500.0, 1900.0]],
     "cell_m": 100.0}
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from gcs.results.geometry import MapGeometry
from gcs.results.plots import PARTIAL_NOTE, png_bytes

__all__ = [
    "COLOURS",
    "MASK_ORIENTATIONS",
    "RB_RU_PANELS",
    "SNAPSHOT_KEYS",
    "BarPanel",
    "metric_bars_figure",
    "pdr_vs_rate_figure",
    "pdr_vs_rate_png",
    "rb_ru_bars_figure",
    "rb_ru_bars_png",
    "route_map_figure",
    "route_map_png",
    "validate_snapshot",
]

SNAPSHOT_KEYS: tuple[str, ...] = ("t", "positions", "routes", "pipes", "masks", "targets", "cell_m")
MASK_ORIENTATIONS: tuple[str, ...] = ("east-west", "north-south")
BS_ID = 0
_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")
COLOURS = _COLOURS
"""The k-th scheme's colour is ``COLOURS[k % len(COLOURS)]`` in every plot of schemes."""

BarPanel = tuple[str, str, bool]
"""A bar panel: (metric, y axis label, whether the metric is a percentage: y axis 0-105)."""
RB_RU_PANELS: tuple[BarPanel, ...] = (
    ("route_breaks", "Rb (route breaks per flow)", False),
    ("route_up_time", "Ru (%)", True),
)


def _title(text: str, partial: bool) -> str:
    return f"{text}\n{PARTIAL_NOTE}" if partial else text


# -- snapshot validation ------------------------------------------------------------------


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"snapshot.{where}: must be a finite number, got {value!r}")
    return float(value)


def _integer(value: Any, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"snapshot.{where}: must be an integer, got {value!r}")
    return value


def _point(value: Any, where: str) -> tuple[float, float]:
    if not isinstance(value, Sequence) or isinstance(value, str) or len(value) != 2:
        raise ValueError(f"snapshot.{where}: must be [east, north], got {value!r}")
    return _number(value[0], f"{where}[0]"), _number(value[1], f"{where}[1]")


def _node_key(key: Any, where: str) -> int:
    text = str(key)
    if isinstance(key, bool) or not text.isdigit():
        raise ValueError(f"snapshot.{where}: keys must be node ids, got {key!r}")
    return int(text)


def _id_map(
    snapshot: Mapping[str, Any], key: str, positions: Mapping[int, Any]
) -> dict[int, list[int]]:
    raw = snapshot[key]
    if not isinstance(raw, Mapping):
        raise ValueError(f"snapshot.{key}: must map flow ids to lists of node ids")
    out: dict[int, list[int]] = {}
    for flow_key, ids in raw.items():
        flow = _node_key(flow_key, key)
        where = f"{key}.{flow_key}"
        if not isinstance(ids, Sequence) or isinstance(ids, str):
            raise ValueError(f"snapshot.{where}: must be a list of node ids, got {ids!r}")
        nodes = [_integer(v, f"{where}[{i}]") for i, v in enumerate(ids)]
        for node in nodes:
            if node not in positions:
                raise ValueError(f"snapshot.{where}: node {node} has no entry in positions")
        out[flow] = nodes
    return out


def validate_snapshot(snapshot: Mapping[str, Any]) -> None:
    """Raise ValueError naming the first bad key if ``snapshot`` breaks the schema.

    Keys beyond :data:`SNAPSHOT_KEYS` are ignored (the engine may add some).
    """
    if not isinstance(snapshot, Mapping):
        raise ValueError("snapshot: must be a mapping")
    for key in SNAPSHOT_KEYS:
        if key not in snapshot:
            raise ValueError(f"snapshot: missing key {key!r}")
    _number(snapshot["t"], "t")
    if _number(snapshot["cell_m"], "cell_m") <= 0:
        raise ValueError(f"snapshot.cell_m: must be > 0, got {snapshot['cell_m']!r}")
    positions = _positions(snapshot)
    routes = _id_map(snapshot, "routes", positions)
    for flow, route in routes.items():
        if len(route) < 2 or route[-1] != BS_ID:
            raise ValueError(
                f"snapshot.routes.{flow}: needs the source first and the BS ({BS_ID}) last, "
                f"got {route}"
            )
    _id_map(snapshot, "pipes", positions)
    _masks(snapshot)
    _targets(snapshot)


def _positions(snapshot: Mapping[str, Any]) -> dict[int, tuple[float, float]]:
    raw = snapshot["positions"]
    if not isinstance(raw, Mapping):
        raise ValueError("snapshot.positions: must map node ids to [east, north]")
    return {
        _node_key(k, "positions"): _point(v, f"positions.{k}")
        for k, v in sorted(raw.items(), key=lambda kv: str(kv[0]))
    }


def _masks(snapshot: Mapping[str, Any]) -> list[tuple[int, int, str, int, int]]:
    raw = snapshot["masks"]
    if not isinstance(raw, Sequence) or isinstance(raw, str):
        raise ValueError("snapshot.masks: must be a list")
    out = []
    for i, mask in enumerate(raw):
        where = f"masks[{i}]"
        if not isinstance(mask, Mapping):
            raise ValueError(f"snapshot.{where}: must be a mapping")
        for key in ("cell", "orientation", "half_long", "half_short"):
            if key not in mask:
                raise ValueError(f"snapshot.{where}: missing key {key!r}")
        cell = mask["cell"]
        if not isinstance(cell, Sequence) or isinstance(cell, str) or len(cell) != 2:
            raise ValueError(f"snapshot.{where}.cell: must be [ix, iy], got {cell!r}")
        ix, iy = _integer(cell[0], f"{where}.cell[0]"), _integer(cell[1], f"{where}.cell[1]")
        orientation = mask["orientation"]
        if orientation not in MASK_ORIENTATIONS:
            raise ValueError(
                f"snapshot.{where}.orientation: must be 'east-west' or 'north-south', "
                f"got {orientation!r}"
            )
        half_long = _integer(mask["half_long"], f"{where}.half_long")
        half_short = _integer(mask["half_short"], f"{where}.half_short")
        if half_long < 0 or half_short < 0:
            raise ValueError(f"snapshot.{where}: half_long and half_short must be >= 0")
        out.append((ix, iy, str(orientation), half_long, half_short))
    return out


def _targets(snapshot: Mapping[str, Any]) -> list[tuple[float, float]]:
    raw = snapshot["targets"]
    if not isinstance(raw, Sequence) or isinstance(raw, str):
        raise ValueError("snapshot.targets: must be a list of [east, north]")
    return [_point(p, f"targets[{i}]") for i, p in enumerate(raw)]


# -- route map ----------------------------------------------------------------------------


def route_map_png(
    snapshot: Mapping[str, Any], geometry: MapGeometry, title: str, partial: bool
) -> bytes:
    """:func:`route_map_figure` as PNG bytes."""
    return png_bytes(route_map_figure(snapshot, geometry, title, partial))


def route_map_figure(
    snapshot: Mapping[str, Any], geometry: MapGeometry, title: str, partial: bool
) -> Figure:
    """The swarm at one instant: masks shaded, UAVs, pipe nodes ringed, routes as lines.

    Masked cells are orange rectangles, every UAV a grey dot, pipe nodes a blue ring, each
    flow's active route a coloured line from its source to the BS, the BS a white square,
    targets red stars. Axes in metres over the map (``geometry``), north up.
    """
    validate_snapshot(snapshot)
    positions = _positions(snapshot)
    routes = _id_map(snapshot, "routes", positions)
    pipes = _id_map(snapshot, "pipes", positions)
    cell_m = float(snapshot["cell_m"])
    fig = Figure(figsize=(7.0, 6.5))
    ax = fig.add_subplot()
    for k, (ix, iy, orientation, half_long, half_short) in enumerate(_masks(snapshot)):
        hx, hy = (half_long, half_short) if orientation == "east-west" else (half_short, half_long)
        ax.add_patch(
            Rectangle(
                ((ix - hx) * cell_m, (iy - hy) * cell_m),
                (2 * hx + 1) * cell_m,
                (2 * hy + 1) * cell_m,
                facecolor="tab:orange",
                edgecolor="darkorange",
                alpha=0.25,
                zorder=1,
                label="masked cells" if k == 0 else "_nolegend_",
            )
        )
    uavs = [p for node, p in positions.items() if node != BS_ID]
    if uavs:
        e, n = zip(*uavs, strict=True)
        ax.plot(e, n, ls="", marker="o", ms=4, color="0.35", zorder=3, label="UAVs")
    pipe_nodes = sorted({node for ids in pipes.values() for node in ids if node != BS_ID})
    if pipe_nodes:
        e, n = zip(*(positions[node] for node in pipe_nodes), strict=True)
        ax.plot(
            e, n, ls="", marker="o", ms=10, mfc="none", mec="tab:blue", mew=1.5, zorder=4,
            label="pipe nodes",
        )  # fmt: skip
    for k, (flow, route) in enumerate(sorted(routes.items())):
        e, n = zip(*(positions[node] for node in route), strict=True)
        ax.plot(
            e, n, lw=2.0, marker="o", ms=5, color=_COLOURS[k % len(_COLOURS)], zorder=5,
            label=f"route of flow {flow} ({len(route) - 1} hops)",
        )  # fmt: skip
    if not routes:
        ax.text(
            0.02, 0.02, "no active route at this instant", transform=ax.transAxes,
            fontsize="small", color="0.3",
        )  # fmt: skip
    bs = positions.get(BS_ID, geometry.bs)
    ax.plot(*bs, marker="s", ms=9, mfc="white", mec="red", mew=1.5, ls="", zorder=6, label="BS")
    targets = _targets(snapshot)
    if targets:
        e, n = zip(*targets, strict=True)
        ax.plot(e, n, marker="*", ms=14, mfc="red", mec="white", ls="", zorder=6, label="targets")
    ax.set_xlim(0.0, geometry.width_m)
    ax.set_ylim(0.0, geometry.height_m)
    ax.set_aspect("equal")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.grid(True, lw=0.3)
    ax.legend(loc="upper right", fontsize="x-small")
    ax.set_title(_title(f"{title} (t = {float(snapshot['t']):.0f} s)", partial), fontsize="medium")
    fig.tight_layout()
    return fig


# -- grid plots ---------------------------------------------------------------------------


def _stat(point: Mapping[str, Any], metric: str) -> tuple[float, float]:
    """(mean, ci95) of a metric at a grid point; NaN for missing or null values."""
    entry = (point.get("summary") or {}).get(metric) or {}

    def num(key: str) -> float:
        v = entry.get(key)
        return float(v) if isinstance(v, int | float) and not isinstance(v, bool) else math.nan

    return num("mean"), num("ci95")


def _schemes_and_rates(points: Sequence[Mapping[str, Any]]) -> tuple[list[str], list[float]]:
    schemes: list[str] = []
    for p in points:
        if str(p["scheme"]) not in schemes:
            schemes.append(str(p["scheme"]))
    rates = sorted({float(p["rate_mbps"]) for p in points})
    return schemes, rates


def _no_data(ax: Axes) -> None:
    ax.text(0.5, 0.5, "no data", ha="center", va="center", transform=ax.transAxes)


def pdr_vs_rate_png(points: Sequence[Mapping[str, Any]], title: str) -> bytes:
    """:func:`pdr_vs_rate_figure` as PNG bytes."""
    return png_bytes(pdr_vs_rate_figure(points, title))


def pdr_vs_rate_figure(points: Sequence[Mapping[str, Any]], title: str) -> Figure:
    """Mean PDR (%) against the data rate, one line per scheme, 95 % CI error bars."""
    schemes, _ = _schemes_and_rates(points)
    fig = Figure(figsize=(7.0, 4.5))
    ax = fig.add_subplot()
    drawn = False
    for k, scheme in enumerate(schemes):
        mine = sorted(
            (float(p["rate_mbps"]), *_stat(p, "pdr")) for p in points if p["scheme"] == scheme
        )
        xs = [r for r, mean, _ in mine if math.isfinite(mean)]
        ys = [mean for _, mean, _ in mine if math.isfinite(mean)]
        ci = [c if math.isfinite(c) else 0.0 for _, mean, c in mine if math.isfinite(mean)]
        if not xs:
            continue
        drawn = True
        ax.errorbar(
            xs, ys, yerr=ci, marker="o", capsize=4, lw=1.8, color=_COLOURS[k % len(_COLOURS)],
            label=scheme,
        )  # fmt: skip
    if drawn:
        ax.legend(loc="lower left", fontsize="small")
    else:
        _no_data(ax)
    ax.set_xlabel("data rate per target (Mbit/s)")
    ax.set_ylabel("PDR (%)")
    ax.set_ylim(0.0, 105.0)
    ax.grid(True, lw=0.3)
    ax.set_title(title, fontsize="medium")
    fig.tight_layout()
    return fig


def rb_ru_bars_png(points: Sequence[Mapping[str, Any]], title: str) -> bytes:
    """:func:`rb_ru_bars_figure` as PNG bytes."""
    return png_bytes(rb_ru_bars_figure(points, title))


def rb_ru_bars_figure(points: Sequence[Mapping[str, Any]], title: str) -> Figure:
    """Two panels of bars with 95 % CI: Rb (breaks per flow) and Ru (%) per scheme.

    One group of bars per data rate (a single group when the grid has one rate).
    """
    return metric_bars_figure(points, RB_RU_PANELS, title)


def metric_bars_figure(
    points: Sequence[Mapping[str, Any]], panels: Sequence[BarPanel], title: str
) -> Figure:
    """One panel per ``(metric, y label, is a percentage)``: a bar per scheme, 95 % CI.

    One group of bars per data rate; a percentage panel's y axis runs 0-105.
    """
    schemes, rates = _schemes_and_rates(points)
    fig = Figure(figsize=(5.0 * len(panels), 4.5))
    width = 0.8 / max(1, len(schemes))
    for col, (metric, label, percent) in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), col + 1)
        drawn = False
        for k, scheme in enumerate(schemes):
            xs, ys, ci = [], [], []
            for g, rate in enumerate(rates):
                match = [
                    p for p in points if p["scheme"] == scheme and float(p["rate_mbps"]) == rate
                ]
                if not match:
                    continue
                mean, c = _stat(match[0], metric)
                if not math.isfinite(mean):
                    continue
                xs.append(g + (k - (len(schemes) - 1) / 2) * width)
                ys.append(mean)
                ci.append(c if math.isfinite(c) else 0.0)
            if xs:
                drawn = True
                ax.bar(
                    xs, ys, width=width, yerr=ci, capsize=4, color=_COLOURS[k % len(_COLOURS)],
                    label=scheme,
                )  # fmt: skip
        ax.set_xticks(np.arange(len(rates)), [f"{r:g} Mbit/s" for r in rates])
        ax.set_ylabel(label)
        if percent:
            ax.set_ylim(0.0, 105.0)
        ax.grid(True, axis="y", lw=0.3)
        if drawn:
            ax.legend(loc="best", fontsize="small")
        else:
            _no_data(ax)
    fig.suptitle(title, fontsize="medium")
    fig.tight_layout()
    return fig
