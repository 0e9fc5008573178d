"""Scans, Cv, F, Vf and the coverage curve on a tiny grid with scripted positions.

Grid: 300 m x 200 m in 100 m cells, so nx = 3, ny = 2 and 6 cells, ``visits[iy, ix]``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.metrics import SwarmMetricsRecorder, jain_index
from gcs.metrics.coverage import cells_of
from uav_agent.mobility.grid import Grid

TINY = Grid(300.0, 200.0, 100.0)
FAR_BS = (10_000.0, 10_000.0)


def recorder(n_uavs: int, window: tuple[float, float]) -> SwarmMetricsRecorder:
    return SwarmMetricsRecorder(TINY, FAR_BS, 50.0, window, n_uavs=n_uavs)


def feed(rec: SwarmMetricsRecorder, track: list[list[tuple[float, float]]]) -> None:
    """``track[k]`` is every UAV's position at t = k (all alive)."""
    for t, row in enumerate(track):
        rec.on_sample(float(t), np.array(row, dtype=np.float64), np.ones(len(row), dtype=bool))


# --- Jain's index -----------------------------------------------------------------------


def test_jain_index_hand_worked() -> None:
    assert jain_index([1, 2, 3, 4]) == pytest.approx(100 / 120)  # 10^2 / (4 * 30)
    assert jain_index([2, 2, 2]) == pytest.approx(1.0)
    assert jain_index([5, 0, 0, 0]) == pytest.approx(0.25)  # 1 / n
    assert jain_index([0, 0, 0]) == 0.0
    with pytest.raises(ValueError):
        jain_index([])


# --- cells ------------------------------------------------------------------------------


def test_cells_of_is_half_open_and_flags_off_map() -> None:
    pts = np.array([[0.0, 0.0], [299.9, 199.9], [300.0, 50.0], [-0.1, 50.0], [150.0, 100.0]])
    assert cells_of(TINY, pts).tolist() == [0, 5, -1, -1, 4]  # iy * nx + ix


# --- one UAV, scripted ------------------------------------------------------------------

# t : position     cell (ix, iy)  scan?             in window [2, 5)?
# 0 : (50, 50)     (0, 0)         yes (first)       no
# 1 : (60, 50)     (0, 0)         no (same cell)    no
# 2 : (150, 50)    (1, 0)         yes               yes
# 3 : (150, 60)    (1, 0)         no                yes
# 4 : (250, 150)   (2, 1)         yes               yes
# 5 : (50, 50)     (0, 0)         yes               no (the window is half-open)
# 6 : (50, 150)    (0, 1)         yes               no
ONE_UAV = [[(50.0, 50.0)], [(60.0, 50.0)], [(150.0, 50.0)], [(150.0, 60.0)], [(250.0, 150.0)],
           [(50.0, 50.0)], [(50.0, 150.0)]]  # fmt: skip


def test_window_counts_cv_vf_fairness() -> None:
    rec = recorder(1, (2.0, 5.0))
    feed(rec, ONE_UAV)
    m = rec.result()
    assert m.visits_window.tolist() == [[0, 1, 0], [0, 0, 1]]
    assert m.scalars["coverage"] == pytest.approx(100.0 * 2 / 6)
    assert m.scalars["visit_frequency"] == pytest.approx(2 / 6)
    assert m.scalars["fairness"] == pytest.approx(2**2 / (6 * 2))


def test_run_counts_and_coverage_curve_from_t0() -> None:
    rec = recorder(1, (2.0, 5.0))
    feed(rec, ONE_UAV)
    m = rec.result()
    assert m.visits_run.tolist() == [[2, 1, 0], [1, 0, 1]]
    assert m.visits_run.dtype == np.int64 and m.visits_run.shape == (2, 3)
    times, percent = m.coverage_curve
    assert times.tolist() == [0, 1, 2, 3, 4, 5, 6]
    assert percent == pytest.approx([100 * k / 6 for k in (1, 1, 2, 2, 3, 3, 4)])
    assert m.samples == 7


def test_staying_in_a_cell_is_one_scan_not_one_per_sample() -> None:
    rec = recorder(1, (0.0, 100.0))
    feed(rec, [[(10.0 + k, 10.0)] for k in range(10)])
    m = rec.result()
    assert int(m.visits_run.sum()) == 1
    assert m.visits_window[0, 0] == 1


def test_two_uavs_entering_one_cell_together_are_two_scans() -> None:
    rec = recorder(2, (0.0, 100.0))
    feed(rec, [[(50.0, 50.0), (250.0, 50.0)], [(150.0, 40.0), (150.0, 60.0)]])
    m = rec.result()
    assert m.visits_run.tolist() == [[1, 2, 1], [0, 0, 0]]
    assert m.coverage_curve[1] == pytest.approx([100 * 2 / 6, 100 * 3 / 6])
    assert m.scalars["fairness"] == pytest.approx(16 / (6 * 6))  # x = (1, 2, 1, 0, 0, 0)


def test_leaving_the_map_and_coming_back_rescans() -> None:
    rec = recorder(1, (0.0, 100.0))
    feed(rec, [[(50.0, 50.0)], [(-50.0, 50.0)], [(50.0, 50.0)]])
    assert rec.result().visits_run[0, 0] == 2


def test_dead_uav_does_not_scan_and_resumes_from_its_last_alive_cell() -> None:
    rec = recorder(2, (0.0, 100.0))
    pos = np.array([[50.0, 50.0], [250.0, 150.0]])
    rec.on_sample(0.0, pos, np.array([True, False]))  # UAV 1 not alive: no scan
    moved = np.array([[150.0, 50.0], [250.0, 150.0]])
    rec.on_sample(1.0, moved, np.array([False, True]))  # UAV 0 dead: its move is not a scan
    rec.on_sample(2.0, moved, np.array([True, True]))  # UAV 0 back, in a new cell: scan
    m = rec.result()
    assert m.visits_run.tolist() == [[1, 1, 0], [0, 0, 1]]


def test_no_sample_in_window_gives_nan_not_zero() -> None:
    rec = recorder(1, (100.0, 200.0))
    feed(rec, ONE_UAV)
    m = rec.result()
    for name in ("coverage", "fairness", "visit_frequency", "node_degree", "bs_connected"):
        assert math.isnan(m.scalars[name]), name
    assert m.window_observed_s == 0.0


def test_samples_in_window_without_scans_give_zero_fairness() -> None:
    rec = recorder(1, (1.0, 100.0))
    feed(rec, [[(50.0, 50.0)], [(50.0, 50.0)], [(60.0, 60.0)]])
    m = rec.result()
    assert m.scalars["fairness"] == 0.0
    assert m.scalars["coverage"] == 0.0
    assert m.scalars["visit_frequency"] == 0.0
