"""The results folder: files, metrics.json shape and round trip, coverage.csv, targets.csv,
PNG plots."""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray

from gcs.metrics import SeedMetrics, SwarmMetricsRecorder
from gcs.results import (
    COVERAGE_CSV,
    COVERAGE_PNG,
    FORMAT_VERSION,
    METRICS_JSON,
    TARGETS_CSV,
    VISITS_HEATMAP_PNG,
    VISITS_NPZ,
    coverage_table,
    targets_csv,
    write_results,
)
from gcs.results.geometry import map_geometry
from gcs.results.plots import PARTIAL_NOTE, coverage_figure, visits_heatmap_figure
from uav_agent.config import Scenario, scenario_to_dict
from uav_agent.mobility.grid import Grid

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
TINY = Grid(300.0, 200.0, 100.0)
TINY_SCENARIO: dict[str, Any] = {
    "name": "tiny",
    "world": {"width_m": 300.0, "height_m": 200.0, "cell_m": 100.0, "bs_position_m": [150.0, 50.0]},
    "targets": {"set": None, "positions_m": [[250.0, 150.0]]},
    "run": {"metrics_start_s": 1.0, "metrics_end_s": 4.0},
}
SWARM_NAMES = {
    "coverage",
    "fairness",
    "visit_frequency",
    "node_degree",
    "bs_connected",
    "components",
    "coverage_time_90",
    "targets_found",
    "target_found_last",
    "target_found_mean",
}


def run_seed(seed: int, n_samples: int = 5) -> SeedMetrics:
    """Two UAVs walking east along the south row; UAV 1 starts one cell later."""
    rec = SwarmMetricsRecorder(TINY, (150.0, 50.0), 120.0, (1.0, 4.0), n_uavs=2, seed=seed)
    for t in range(n_samples):
        e = (50.0 + 60.0 * t + 10.0 * seed) % 300.0
        pos = np.array([[e, 50.0], [(e + 100.0) % 300.0, 150.0]])
        rec.on_sample(float(t), pos, np.ones(2, dtype=bool))
    return rec.result()


@pytest.fixture
def seeds() -> list[SeedMetrics]:
    return [run_seed(1), run_seed(2), run_seed(3)]


def read_json(path: Path) -> dict[str, Any]:
    with path.open() as f:
        data = json.load(f)
    assert isinstance(data, dict)
    return data


# --- files and metrics.json -------------------------------------------------------------


def test_writes_every_file_and_nothing_else(tmp_path: Path, seeds: list[SeedMetrics]) -> None:
    out = write_results(tmp_path / "r", scenario=TINY_SCENARIO, seeds=seeds, partial=False)
    assert out == tmp_path / "r"
    names = {p.name for p in out.iterdir()}
    assert names == {
        METRICS_JSON,
        COVERAGE_CSV,
        TARGETS_CSV,
        VISITS_NPZ,
        COVERAGE_PNG,
        VISITS_HEATMAP_PNG,
    }
    assert (out / TARGETS_CSV).read_text() == "seed,target,east_m,north_m,found_s,node\n"


def test_metrics_json_has_the_documented_shape(tmp_path: Path, seeds: list[SeedMetrics]) -> None:
    write_results(tmp_path, scenario=TINY_SCENARIO, seeds=seeds, partial=False, extra={"cmd": "x"})
    doc = read_json(tmp_path / METRICS_JSON)
    assert set(doc) == {
        "format_version",
        "partial",
        "status",
        "reasons",
        "scenario",
        "seeds",
        "summary",
        "extra",
    }
    assert doc["status"] == "ok" and doc["reasons"] == []
    assert doc["format_version"] == FORMAT_VERSION == 1
    assert doc["partial"] is False
    assert doc["scenario"] == TINY_SCENARIO
    assert doc["extra"] == {"cmd": "x"}
    assert [s["seed"] for s in doc["seeds"]] == [1, 2, 3]
    first = doc["seeds"][0]
    assert set(first) == {
        "seed",
        "scalars",
        "per_uav",
        "window_s",
        "window_mode",
        "window_observed_s",
        "samples",
        "targets",
    }
    assert first["window_s"] == [1.0, 4.0]
    assert first["window_mode"] == "fixed" and first["targets"] == []
    assert first["samples"] == 5
    assert len(first["per_uav"]["bs_connected"]) == 2
    assert set(doc["summary"]) == SWARM_NAMES
    for name, entry in doc["summary"].items():
        assert set(entry) == {"mean", "ci95", "per_seed"}, name
        values = [s.scalars[name] for s in seeds]
        if all(math.isnan(v) for v in values):  # e.g. no target, 90 % never reached: null
            assert entry == {"mean": None, "ci95": None, "per_seed": [None] * 3}, name
            continue
        assert entry["per_seed"] == values
        assert entry["mean"] == pytest.approx(np.mean(values))


def test_summary_values_round_trip(tmp_path: Path) -> None:
    a = run_seed(1).with_scalars({"pdr": 0.5})
    b = run_seed(2).with_scalars({"pdr": 0.7})
    write_results(tmp_path, scenario=TINY_SCENARIO, seeds=[a, b], partial=False)
    pdr = read_json(tmp_path / METRICS_JSON)["summary"]["pdr"]
    # s = 0.1414...; ci95 = 12.706 * s / sqrt(2) = 12.706 * 0.1
    assert pdr["mean"] == pytest.approx(0.6)
    assert pdr["ci95"] == pytest.approx(1.2706)
    assert pdr["per_seed"] == [0.5, 0.7]


def test_partial_flag_and_nan_as_null(tmp_path: Path) -> None:
    short = run_seed(1, n_samples=1)  # stopped at t = 0: nothing measured in the window
    write_results(tmp_path, scenario=TINY_SCENARIO, seeds=[short], partial=True)
    doc = read_json(tmp_path / METRICS_JSON)
    assert doc["partial"] is True
    assert doc["summary"]["coverage"] == {"mean": None, "ci95": None, "per_seed": [None]}
    assert doc["seeds"][0]["per_uav"]["bs_connected"] == [None, None]
    assert "NaN" not in (tmp_path / METRICS_JSON).read_text()


def test_no_seeds_still_writes_everything(tmp_path: Path) -> None:
    write_results(tmp_path, scenario=TINY_SCENARIO, seeds=[], partial=True)
    doc = read_json(tmp_path / METRICS_JSON)
    assert doc["seeds"] == [] and doc["summary"] == {} and doc["partial"] is True
    assert (tmp_path / COVERAGE_CSV).read_text() == "t_s,mean\n"
    assert (tmp_path / VISITS_HEATMAP_PNG).read_bytes().startswith(PNG_SIGNATURE)


def test_refuses_duplicate_seeds_and_mismatched_metrics(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="duplicate"):
        write_results(tmp_path, scenario={}, seeds=[run_seed(1), run_seed(1)], partial=False)
    odd = run_seed(2).with_scalars({"pdr": 1.0})
    with pytest.raises(ValueError, match="pdr"):
        write_results(tmp_path, scenario={}, seeds=[run_seed(1), odd], partial=False)
    assert list(tmp_path.iterdir()) == []  # refused before writing anything


def test_full_scenario_dict_is_written_back(tmp_path: Path) -> None:
    scenario = scenario_to_dict(Scenario())
    rec = SwarmMetricsRecorder.from_scenario(Scenario())
    rec.on_sample(0.0, np.full((30, 2), 3000.0), np.ones(30, dtype=bool))
    write_results(tmp_path, scenario=scenario, seeds=[rec.result()], partial=False)
    assert read_json(tmp_path / METRICS_JSON)["scenario"] == json.loads(json.dumps(scenario))


# --- atomic writes ----------------------------------------------------------------------


def test_failed_write_keeps_the_old_file_and_leaves_no_temp(
    tmp_path: Path, seeds: list[SeedMetrics], monkeypatch: pytest.MonkeyPatch
) -> None:
    write_results(tmp_path, scenario=TINY_SCENARIO, seeds=seeds, partial=False)
    before = (tmp_path / METRICS_JSON).read_bytes()

    def broken_replace(src: Any, dst: Any) -> None:
        raise OSError("disk gone")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError, match="disk gone"):
        write_results(tmp_path, scenario=TINY_SCENARIO, seeds=seeds[:1], partial=True)
    monkeypatch.undo()
    assert (tmp_path / METRICS_JSON).read_bytes() == before
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


# --- coverage.csv -----------------------------------------------------------------------


def test_coverage_csv_columns_and_rows(tmp_path: Path, seeds: list[SeedMetrics]) -> None:
    write_results(tmp_path, scenario=TINY_SCENARIO, seeds=seeds, partial=False)
    with (tmp_path / COVERAGE_CSV).open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == ["t_s", "seed_1", "seed_2", "seed_3", "mean"]
    assert [float(r["t_s"]) for r in rows] == [0.0, 1.0, 2.0, 3.0, 4.0]
    for k, row in enumerate(rows):
        per_seed = [float(row[f"seed_{s.seed}"]) for s in seeds]
        assert per_seed == pytest.approx([s.coverage_curve[1][k] for s in seeds])
        assert float(row["mean"]) == pytest.approx(np.mean(per_seed))


def test_coverage_table_on_the_union_of_sample_times() -> None:
    # Seed 1 sampled at 0, 1, 2; seed 2 at 0, 2, 3 (values chosen by hand).
    a = run_seed(1, n_samples=3)
    b = run_seed(2, n_samples=3)
    b = _with_curve(b, np.array([0.0, 2.0, 3.0]), np.array([10.0, 20.0, 30.0]))
    a = _with_curve(a, np.array([0.0, 1.0, 2.0]), np.array([5.0, 15.0, 25.0]))
    table = coverage_table([a, b])
    assert table.times_s.tolist() == [0.0, 1.0, 2.0, 3.0]
    assert table.percent[:, 0][:3].tolist() == [5.0, 15.0, 25.0]
    assert math.isnan(table.percent[3, 0])  # after seed 1's last sample
    assert table.percent[:, 1].tolist() == [10.0, 10.0, 20.0, 30.0]  # 1.0 held from 0.0
    assert table.mean.tolist() == [7.5, 12.5, 22.5, 30.0]
    assert table.to_csv().splitlines()[4] == "3.0,,30.0,30.0"


def _with_curve(m: SeedMetrics, t: NDArray[np.float64], p: NDArray[np.float64]) -> SeedMetrics:
    return dataclasses.replace(m, coverage_curve=(t, p))


# --- plots ------------------------------------------------------------------------------


def test_plots_are_png_files(tmp_path: Path, seeds: list[SeedMetrics]) -> None:
    write_results(tmp_path, scenario=TINY_SCENARIO, seeds=seeds, partial=False)
    for name in (COVERAGE_PNG, VISITS_HEATMAP_PNG):
        data = (tmp_path / name).read_bytes()
        assert data.startswith(PNG_SIGNATURE), name
        assert len(data) > 10_000, name


def test_coverage_figure_lines_window_and_partial_title(seeds: list[SeedMetrics]) -> None:
    table = coverage_table(seeds)
    fig = coverage_figure(table, [(1.0, 4.0)], "tiny", partial=True)
    ax = fig.axes[0]
    assert PARTIAL_NOTE in ax.get_title()
    assert len(ax.lines) == len(seeds) + 1  # one per seed, then the mean
    widths = [line.get_linewidth() for line in ax.lines]
    assert widths[-1] > max(widths[:-1])  # the mean is bold
    shade = ax.patches[0].get_extents()
    assert shade.width > 0
    full = coverage_figure(table, [(1.0, 4.0)], "tiny", partial=False)
    assert PARTIAL_NOTE not in full.axes[0].get_title()
    several = coverage_figure(table, [(1.0, 4.0), (2.5, 4.0)], "tiny", partial=False)
    spans = [patch.get_extents() for patch in several.axes[0].patches]
    assert len(spans) == 2 and spans[1].x0 > spans[0].x0  # one shade per seed's window
    assert len(coverage_figure(table, [], "tiny", partial=False).axes[0].patches) == 0


def test_heatmap_orientation_and_markers(seeds: list[SeedMetrics]) -> None:
    geometry = map_geometry(TINY_SCENARIO)
    visits = np.mean([s.visits_run for s in seeds], axis=0)
    fig = visits_heatmap_figure(visits, geometry, "tiny", "scans", partial=False)
    ax = fig.axes[0]
    image = ax.images[0]
    assert image.origin == "lower"  # row 0 (south) at the bottom: north up
    assert tuple(np.asarray(image.get_extent())) == (0.0, 300.0, 0.0, 200.0)  # metres, SW origin
    assert np.asarray(image.get_array()).tolist() == visits.tolist()
    markers = {line.get_label(): np.asarray(line.get_xydata()).tolist() for line in ax.lines}
    assert markers["BS"] == [[150.0, 50.0]]
    assert markers["targets"] == [[250.0, 150.0]]


def test_named_target_set_is_resolved() -> None:
    g = map_geometry({"targets": {"set": "C4", "positions_m": []}})
    assert g.targets == ((1000.0, 4500.0), (3000.0, 5000.0), (5000.0, 4500.0))
    assert g.bs == (3000.0, 200.0) and g.shape == (60, 60)


# --- targets ----------------------------------------------------------------------------


def target_seed(seed: int, found: dict[int, tuple[float, int]]) -> SeedMetrics:
    """Two targets, after-targets window of 3 s; ``found``: target -> (time, node)."""
    rec = SwarmMetricsRecorder(
        TINY,
        (150.0, 50.0),
        120.0,
        (1.0, 4.0),
        n_uavs=1,
        seed=seed,
        window_mode="after-targets",
        target_positions=((250.0, 150.0), (50.0, 150.0)),
        run_end_s=10.0,
    )
    for t in range(10):
        rec.on_sample(float(t), np.array([[50.0 + 100.0 * (t % 3), 50.0]]), np.ones(1, dtype=bool))
    for target, (when, node) in found.items():
        rec.on_target_found(when, target, node)
    return rec.result()


def test_targets_csv_and_the_found_times_in_metrics_json(tmp_path: Path) -> None:
    both = target_seed(1, {0: (2.0, 4), 1: (3.5, 2)})
    one = target_seed(2, {1: (6.0, 5)})
    write_results(tmp_path, scenario=TINY_SCENARIO, seeds=[one, both], partial=False)
    rows = list(csv.DictReader((tmp_path / TARGETS_CSV).open()))
    assert [(r["seed"], r["target"], r["found_s"], r["node"]) for r in rows] == [
        ("1", "0", "2.0", "4"),
        ("1", "1", "3.5", "2"),
        ("2", "0", "", ""),  # never found: empty fields
        ("2", "1", "6.0", "5"),
    ]
    assert (rows[0]["east_m"], rows[0]["north_m"]) == ("250.0", "150.0")
    doc = read_json(tmp_path / METRICS_JSON)
    never, found = doc["seeds"]
    assert found["window_s"] == [3.5, 6.5] and found["window_mode"] == "after-targets"
    assert never["window_s"] is None and never["window_observed_s"] == 0.0
    assert never["targets"][0] == {
        "target": 0,
        "position_m": [250.0, 150.0],
        "found_s": None,
        "node": None,
    }
    summary = doc["summary"]
    assert summary["target_found_1"]["per_seed"] == [6.0, 3.5]
    assert summary["target_found_1"]["mean"] == pytest.approx(4.75)
    assert summary["target_found_1"]["ci95"] == pytest.approx(12.706 * 1.25)
    # The last target's time and the window's metrics only for the seed that found both.
    assert summary["target_found_last"] == {"mean": 3.5, "ci95": 0.0, "per_seed": [None, 3.5]}
    assert summary["coverage"]["per_seed"][0] is None
    assert summary["targets_found"]["per_seed"] == [1.0, 2.0]
    assert targets_csv([]) == "seed,target,east_m,north_m,found_s,node\n"
