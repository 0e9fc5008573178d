"""Routing plots: the route map (and its snapshot validation), PDR vs rate, Rb/Ru bars."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from matplotlib.axes import Axes
from matplotlib.container import ErrorbarContainer
from matplotlib.patches import Rectangle

from gcs.results import ROUTE_MAP_PNG, write_results
from gcs.results.geometry import map_geometry
from gcs.results.plots import PARTIAL_NOTE
from gcs.results.routing_plots import (
    pdr_vs_rate_figure,
    pdr_vs_rate_png,
    rb_ru_bars_figure,
    rb_ru_bars_png,
    route_map_figure,
    route_map_png,
    validate_snapshot,
)
from tests.gcs.test_writer import TINY_SCENARIO, run_seed

PNG = b"\x89PNG"
SNAPSHOT: dict[str, Any] = {
    "t": 1500.0,
    "positions": {"0": [3000.0, 200.0], "3": [3000.0, 1100.0], "5": [2900.0, 1900.0],
                  "7": [2500.0, 2700.0], "8": [4000.0, 4000.0]},
    "routes": {"7": [7, 5, 3, 0]},
    "pipes": {"7": [7, 5, 3, 0, 8]},
    "masks": [{"cell": [29, 19], "orientation": "east-west", "half_long": 10, "half_short": 5},
              {"cell": [30, 11], "orientation": "north-south", "half_long": 10, "half_short": 5}],
    "targets": [[2500.0, 2700.0]],
    "cell_m": 100.0,
}  # fmt: skip
GEOMETRY = map_geometry({"name": "c1"})
POINTS: list[dict[str, Any]] = [
    {"scheme": s, "rate_mbps": r, "dir": f"{s}-{r:g}Mbps",
     "summary": {"pdr": {"mean": p, "ci95": 2.0, "per_seed": [p]},
                 "route_breaks": {"mean": rb, "ci95": 0.5, "per_seed": [rb]},
                 "route_up_time": {"mean": ru, "ci95": None, "per_seed": [ru]}}}
    for s, r, p, rb, ru in [("tc-pipe", 1.0, 95.0, 2.0, 97.0), ("tc-pipe", 3.5, 80.0, 3.0, 93.0),
                            ("aodv", 1.0, 70.0, 9.0, 80.0), ("aodv", 3.5, None, 12.0, 75.0)]
]  # fmt: skip


def test_route_map_is_a_png() -> None:
    data = route_map_png(SNAPSHOT, GEOMETRY, "c1", partial=False)
    assert data.startswith(PNG) and len(data) > 10_000


def test_route_map_draws_masks_routes_pipes_and_nodes() -> None:
    ax = route_map_figure(SNAPSHOT, GEOMETRY, "c1", partial=True).axes[0]
    assert PARTIAL_NOTE in ax.get_title() and "t = 1500 s" in ax.get_title()
    rects = [p.get_bbox().bounds for p in rectangles(ax)]
    # East-west mask: 21 cells in e, 11 in n, centred on cell (29, 19): [1900, 4000] x [1400, 2500].
    assert rects[0] == pytest.approx((1900.0, 1400.0, 2100.0, 1100.0))
    assert rects[1] == pytest.approx((2500.0, 100.0, 1100.0, 2100.0))  # 11 x 21 cells
    lines = {line.get_label(): np.asarray(line.get_xydata()).tolist() for line in ax.lines}
    assert lines["route of flow 7 (3 hops)"] == [
        [2500.0, 2700.0],
        [2900.0, 1900.0],
        [3000.0, 1100.0],
        [3000.0, 200.0],
    ]
    assert len(lines["UAVs"]) == 4  # every node but the BS
    assert sorted(map(tuple, lines["pipe nodes"])) == sorted(
        [(3000.0, 1100.0), (2900.0, 1900.0), (2500.0, 2700.0), (4000.0, 4000.0)]
    )
    assert lines["BS"] == [[3000.0, 200.0]] and lines["targets"] == [[2500.0, 2700.0]]


def rectangles(ax: Axes) -> list[Rectangle]:
    out = [p for p in ax.patches if isinstance(p, Rectangle)]
    assert len(out) == len(ax.patches)
    return out


def errorbars(ax: Axes) -> list[ErrorbarContainer]:
    out = [c for c in ax.containers if isinstance(c, ErrorbarContainer)]
    assert len(out) == len(ax.containers)
    return out


def _broken(path: str, value: Any) -> dict[str, Any]:
    snap = copy.deepcopy(SNAPSHOT)
    keys = path.split("/")
    target: Any = snap
    for k in keys[:-1]:
        target = target[int(k)] if isinstance(target, list) else target[k]
    if value is _DELETE:
        del target[keys[-1]]
    else:
        target[int(keys[-1]) if isinstance(target, list) else keys[-1]] = value
    return snap


_DELETE = object()


@pytest.mark.parametrize(
    ("path", "value", "message"),
    [
        ("cell_m", _DELETE, "missing key 'cell_m'"),
        ("t", "noon", "snapshot.t"),
        ("cell_m", 0.0, "snapshot.cell_m"),
        ("positions/3", [1.0], "snapshot.positions.3"),
        ("routes/7", [7, 6, 0], "snapshot.routes.7: node 6"),
        ("routes/7", [7, 5, 3], "snapshot.routes.7: needs the source first and the BS"),
        ("pipes/7", "7,5", "snapshot.pipes.7"),
        ("masks/0/orientation", "diagonal", "snapshot.masks[0].orientation"),
        ("masks/1/half_long", 2.5, "snapshot.masks[1].half_long"),
        ("masks/0/cell", [1, 2, 3], "snapshot.masks[0].cell"),
        ("targets", [[1.0, float("nan")]], "snapshot.targets[0][1]"),
    ],
)
def test_a_bad_snapshot_names_the_bad_key(path: str, value: Any, message: str) -> None:
    snap = _broken(path, value)
    with pytest.raises(ValueError, match=message.replace("[", r"\[").replace("]", r"\]")):
        validate_snapshot(snap)
    with pytest.raises(ValueError):
        route_map_png(snap, GEOMETRY, "c1", partial=False)


def test_write_results_draws_route_map_only_when_given(tmp_path: Path) -> None:
    seeds = [run_seed(1)]
    write_results(tmp_path / "a", scenario=TINY_SCENARIO, seeds=seeds, partial=False)
    assert not (tmp_path / "a" / ROUTE_MAP_PNG).exists()
    write_results(tmp_path / "b", scenario=TINY_SCENARIO, seeds=seeds, partial=True,
                  snapshot=SNAPSHOT)  # fmt: skip
    assert (tmp_path / "b" / ROUTE_MAP_PNG).read_bytes().startswith(PNG)
    with pytest.raises(ValueError, match="missing key 'masks'"):
        write_results(tmp_path / "c", scenario=TINY_SCENARIO, seeds=seeds, partial=False,
                      snapshot={k: v for k, v in SNAPSHOT.items() if k != "masks"})  # fmt: skip
    assert not (tmp_path / "c").exists()  # refused before writing anything


def test_pdr_vs_rate_lines_and_error_bars() -> None:
    assert pdr_vs_rate_png(POINTS, "c1").startswith(PNG)
    ax = pdr_vs_rate_figure(POINTS, "c1").axes[0]
    containers = errorbars(ax)
    data = {c.get_label(): np.asarray(c.lines[0].get_xydata()).tolist() for c in containers}
    assert data == {"tc-pipe": [[1.0, 95.0], [3.5, 80.0]], "aodv": [[1.0, 70.0]]}  # null left out
    bars = containers[0].lines[2][0].get_segments()  # the CI bars of tc-pipe: mean +- 2
    assert [seg.tolist() for seg in bars] == [
        [[1.0, 93.0], [1.0, 97.0]],
        [[3.5, 78.0], [3.5, 82.0]],
    ]


def test_rb_ru_bars_grouped_by_rate() -> None:
    assert rb_ru_bars_png(POINTS, "c1").startswith(PNG)
    rb, ru = rb_ru_bars_figure(POINTS, "c1").axes
    heights = [round(p.get_height(), 6) for p in rectangles(rb)]
    assert heights == [2.0, 3.0, 9.0, 12.0]  # tc-pipe at 1, 3.5; then aodv at 1, 3.5
    centres = [round(p.get_x() + p.get_width() / 2, 6) for p in rectangles(rb)]
    assert centres == [-0.2, 0.8, 0.2, 1.2]  # group per rate, one bar per scheme
    assert [t.get_text() for t in rb.get_xticklabels()] == ["1 Mbit/s", "3.5 Mbit/s"]
    assert [round(p.get_height(), 6) for p in rectangles(ru)] == [97.0, 93.0, 80.0, 75.0]


def test_grid_plots_with_no_data_still_draw() -> None:
    assert pdr_vs_rate_png([], "empty").startswith(PNG)
    assert rb_ru_bars_png([{"scheme": "aodv", "rate_mbps": 1.0, "summary": {}}], "e").startswith(
        PNG
    )
