"""Scans, Cv, F, Vf, the coverage curve, the after-targets window and the target-found
times on a tiny grid with scripted positions.

Grid: 300 m x 200 m in 100 m cells, so nx = 3, ny = 2 and 6 cells, ``visits[iy, ix]``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray

from gcs.engine import SwarmEngine
from gcs.metrics import SeedMetrics, SwarmMetricsRecorder, jain_index
from gcs.metrics.coverage import cells_of
from uav_agent.config import Scenario
from uav_agent.config.loader import with_overrides
from uav_agent.core.io import Record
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


def test_coverage_time_90_is_the_first_sample_with_90_percent() -> None:
    # 6 cells: 5 of 6 is 83 %, so 90 % needs all 6; the sixth is entered at t = 4.
    track = [[(50.0, 50.0)], [(150.0, 50.0)], [(250.0, 50.0)], [(250.0, 150.0)],
             [(150.0, 150.0)], [(50.0, 150.0)]]  # fmt: skip
    rec = recorder(1, (0.0, 100.0))
    feed(rec, track[:5])
    assert math.isnan(rec.result().scalars["coverage_time_90"])  # never reached: null
    rec.on_sample(5.0, np.array(track[5]), np.ones(1, dtype=bool))
    assert rec.result().scalars["coverage_time_90"] == 5.0


# --- only searching UAVs scan -----------------------------------------------------------

# UAV 0 searches along the south row; UAV 1 circles the map's centre (150, 100) with a 60 m
# radius, through cells (0, 0), (1, 0), (1, 1), (0, 1) ... every lap, as a target UAV does.
SEARCH_ROW = [(50.0 + 50.0 * (k % 5), 50.0) for k in range(40)]
CIRCLE = [
    (150.0 + 60.0 * math.cos(k * math.pi / 4), 100.0 + 60.0 * math.sin(k * math.pi / 4))
    for k in range(40)
]


def _two_uavs(searching: NDArray[np.bool_] | None) -> SeedMetrics:
    rec = recorder(2, (10.0, 40.0))
    for t, (a, b) in enumerate(zip(SEARCH_ROW, CIRCLE, strict=True)):
        rec.on_sample(float(t), np.array([a, b]), np.ones(2, dtype=bool), searching)
    return rec.result()


def test_a_circling_target_uav_adds_no_scans() -> None:
    solo = recorder(1, (10.0, 40.0))
    for t, a in enumerate(SEARCH_ROW):
        solo.on_sample(float(t), np.array([a]), np.ones(1, dtype=bool))
    alone = solo.result()
    with_target = _two_uavs(np.array([True, False]))
    every_lap = _two_uavs(None)  # the old rule: every UAV scans
    assert np.array_equal(with_target.visits_run, alone.visits_run)
    assert np.array_equal(with_target.visits_window, alone.visits_window)
    for name in ("coverage", "fairness", "visit_frequency", "coverage_time_90"):
        assert with_target.scalars[name] == alone.scalars[name] or (
            math.isnan(with_target.scalars[name]) and math.isnan(alone.scalars[name])
        ), name
    # Counting the laps piles scans on the circled cells and changes F.
    laps = every_lap.visits_window - alone.visits_window
    assert laps.sum() >= 3 * 4  # 4 cells a lap, a lap every 8 s: 3.75 laps in the window
    assert every_lap.scalars["fairness"] != pytest.approx(alone.scalars["fairness"])


def test_a_released_relay_scans_the_cell_it_is_in() -> None:
    rec = recorder(1, (0.0, 100.0))
    at = np.array([[50.0, 50.0]])
    rec.on_sample(0.0, np.array([[250.0, 50.0]]), np.ones(1, dtype=bool), np.array([True]))
    rec.on_sample(1.0, at, np.ones(1, dtype=bool), np.array([False]))  # a relay: no scan
    rec.on_sample(2.0, at, np.ones(1, dtype=bool), np.array([False]))
    rec.on_sample(3.0, at, np.ones(1, dtype=bool), np.array([True]))  # released, same cell
    rec.on_sample(4.0, at, np.ones(1, dtype=bool), np.array([True]))  # staying: no new scan
    assert rec.result().visits_run.tolist() == [[1, 0, 1], [0, 0, 0]]


def test_searching_must_be_a_bool_per_uav() -> None:
    rec = recorder(2, (0.0, 100.0))
    pos = np.zeros((2, 2))
    with pytest.raises(ValueError, match="searching"):
        rec.on_sample(0.0, pos, np.ones(2, dtype=bool), np.ones(3, dtype=bool))
    with pytest.raises(ValueError, match="searching"):
        rec.on_sample(0.0, pos, np.ones(2, dtype=bool), np.ones(2, dtype=int))


# --- the after-targets window and the target-found times --------------------------------

TARGETS = ((50.0, 50.0), (250.0, 150.0))


def after_targets(run_end_s: float | None = 20.0) -> SwarmMetricsRecorder:
    # The fixed window (1, 4) only gives the length: 3 s.
    return SwarmMetricsRecorder(
        TINY,
        FAR_BS,
        50.0,
        (1.0, 4.0),
        n_uavs=1,
        window_mode="after-targets",
        target_positions=TARGETS,
        run_end_s=run_end_s,
    )


# One UAV stepping through the six cells and back: a new cell, so a scan, every second.
TOUR = [(50.0 + 100.0 * (k % 3), 50.0 + 100.0 * ((k // 3) % 2)) for k in range(12)]


def feed_tour(rec: SwarmMetricsRecorder, steps: int = 12) -> None:
    for t in range(steps):
        rec.on_sample(float(t), np.array([TOUR[t]]), np.ones(1, dtype=bool))


def test_after_targets_window_starts_when_the_last_target_is_found() -> None:
    rec = after_targets()
    feed_tour(rec)
    rec.on_target_found(4.5, 1, 7)
    rec.on_target_found(2.5, 0, 3)
    m = rec.result()
    assert m.window == (4.5, 7.5)
    assert m.window_mode == "after-targets"
    # Scans at t = 5, 6, 7 (cells 5, 0, 1 of the tour), and none before or after.
    assert int(m.visits_window.sum()) == 3
    assert m.visits_window.reshape(-1)[[5, 0, 1]].tolist() == [1, 1, 1]
    # The sample at 4 holds [4, 5): half a second in the window; at 7, [7, 8): half.
    assert m.window_observed_s == pytest.approx(3.0)
    assert m.scalars["target_found_0"] == 2.5 and m.scalars["target_found_1"] == 4.5
    assert m.scalars["target_found_last"] == 4.5
    assert m.scalars["target_found_mean"] == pytest.approx(3.5)
    assert m.scalars["targets_found"] == 2.0
    assert [(f.target, f.found_s, f.node) for f in m.targets] == [(0, 2.5, 3), (1, 4.5, 7)]
    assert m.targets[1].position_m == (250.0, 150.0)


def test_after_targets_window_is_cut_at_the_run_end() -> None:
    rec = after_targets(run_end_s=10.0)
    feed_tour(rec, 10)
    rec.on_target_found(1.0, 0, 3)
    rec.on_target_found(8.25, 1, 4)
    m = rec.result()
    assert m.window == (8.25, 10.0)
    assert m.window_observed_s == pytest.approx(0.75 + 1.0)  # [8.25, 9) and [9, 10)


def test_the_earliest_finding_counts_and_records_are_read() -> None:
    rec = after_targets()
    feed_tour(rec)
    records = [
        Record(3.0, 5, "target_found", {"target": 0, "cell": [0, 0]}),
        Record(2.0, 6, "waypoint", {"reason": "best"}),
        Record(6.0, 9, "target_found", {"target": 1, "cell": [2, 1]}),
        Record(2.0, 8, "target_found", {"target": 0, "cell": [0, 0]}),
        Record(1.0, 2, "target_found", {"target": 5, "cell": [9, 9]}),  # no such target
    ]
    rec.take_records(records)
    rec.take_records(records)  # twice is the same
    m = rec.result()
    assert [(f.found_s, f.node) for f in m.targets] == [(2.0, 8), (6.0, 9)]
    assert m.window == (6.0, 9.0)


def test_a_target_never_found_leaves_no_window() -> None:
    rec = after_targets()
    feed_tour(rec)
    rec.on_target_found(2.0, 0, 3)
    m = rec.result()
    assert m.window is None and m.window_observed_s == 0.0
    window_metrics = ("coverage", "fairness", "visit_frequency", "node_degree", "bs_connected")
    unknown = ("components", "target_found_last", "target_found_mean", "target_found_1")
    for name in window_metrics + unknown:
        assert math.isnan(m.scalars[name]), name
    assert m.scalars["targets_found"] == 1.0 and m.scalars["target_found_0"] == 2.0
    assert int(m.visits_window.sum()) == 0
    # What does not depend on the window is still measured.
    assert int(m.visits_run.sum()) == 12 and m.scalars["coverage_time_90"] == 5.0
    assert m.targets[1].node is None and math.isnan(m.targets[1].found_s)


def test_fixed_mode_and_no_targets_use_the_configured_window() -> None:
    fixed = SwarmMetricsRecorder(TINY, FAR_BS, 50.0, (1.0, 4.0), n_uavs=1, target_positions=TARGETS)
    no_targets = SwarmMetricsRecorder(
        TINY, FAR_BS, 50.0, (1.0, 4.0), n_uavs=1, window_mode="after-targets"
    )
    for rec in (fixed, no_targets):
        feed_tour(rec)
        rec.on_target_found(6.0, 0, 1)
        m = rec.result()
        assert m.window == (1.0, 4.0)
        assert int(m.visits_window.sum()) == 3  # t = 1, 2, 3
    assert fixed.result().scalars["targets_found"] == 1.0
    assert no_targets.result().scalars["targets_found"] == 0.0
    assert math.isnan(no_targets.result().scalars["target_found_last"])
    assert "target_found_0" not in no_targets.result().scalars


def test_fixed_mode_keeps_no_positions_outside_the_window() -> None:
    rec = recorder(1, (3.0, 5.0))
    feed(rec, ONE_UAV)
    kept = [k for k, state in enumerate(rec._states) if state is not None]
    assert kept == [3, 4]  # 2 holds [2, 3), which ends where the window starts; 5, 6 after


# --- in the engine ------------------------------------------------------------------------


Sample = tuple[float, NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_]]


def _engine_scenario(target: tuple[float, float], duration_s: float) -> Scenario:
    east, north = target
    return with_overrides(
        Scenario(),
        [
            "swarm.uavs=8",
            f"run.duration_s={duration_s}",
            "run.metrics_start_s=0",
            f"run.metrics_end_s={min(200.0, duration_s)}",
            "run.metrics_window=after-targets",
            "targets.set=null",
            f"targets.positions_m=[[{east}, {north}]]",
        ],
    )


def _spied_engine(s: Scenario) -> tuple[SwarmEngine, list[Sample], SwarmMetricsRecorder]:
    """An engine whose recorder's samples are also kept and fed, without roles, to a second
    recorder (the old rule: every UAV scans)."""
    engine = SwarmEngine(s, 3)
    samples: list[Sample] = []
    every_uav = SwarmMetricsRecorder.from_scenario(s, 3)
    record = engine.recorder.on_sample

    def spy(t: float, pos: Any, alive: Any, searching: Any = None) -> None:
        samples.append((t, np.array(pos), np.array(alive), np.array(searching)))
        every_uav.on_sample(t, pos, alive)
        record(t, pos, alive, searching)

    engine.recorder.on_sample = spy  # type: ignore[method-assign,assignment]
    return engine, samples, every_uav


def _a_cell_flown_through(engine: SwarmEngine, samples: list[Sample]) -> tuple[float, float]:
    """The centre of a cell a UAV is in at three samples in a row after t = 40 s (so that its
    4 Hz sensor looks from inside it), away from the launch box."""
    grid = engine.params.grid
    for k in range(1, len(samples) - 1):
        if samples[k][0] < 40.0:
            continue
        for i in range(engine.n):
            cells = {grid.cell_of(*samples[j][1][i]) for j in (k - 1, k, k + 1)}
            (cx, cy), *more = cells
            if not more and cy >= 6 and grid.cell_in_map(cx, cy):  # launch box: north < 500 m
                return ((cx + 0.5) * grid.cell_m, (cy + 0.5) * grid.cell_m)
    raise AssertionError("no UAV stayed in one cell for three samples")


def test_engine_target_uav_laps_are_not_scans_and_do_not_change_cv_or_f() -> None:
    # Mobility does not depend on where an unseen target is: a pilot run with the target
    # out of reach shows a cell a searcher flies through, and the target goes there.
    pilot, pilot_samples, _ = _spied_engine(_engine_scenario((5950.0, 5950.0), 100.0))
    pilot.run()
    s = _engine_scenario(_a_cell_flown_through(pilot, pilot_samples), 300.0)
    engine, samples, every_uav = _spied_engine(s)
    result = engine.run()
    m = result.metrics
    (found,) = [r for r in result.records if r.kind == "target_found"]
    assert m.window == (found.time_s, min(found.time_s + 200.0, 300.0))
    assert m.scalars["target_found_0"] == found.time_s and m.scalars["targets_found"] == 1.0
    assert m.targets[0].node == found.node_id

    # A plain per-UAV loop over the same samples gives the recorder's scans.
    grid = engine.params.grid
    expected = np.zeros(grid.shape, dtype=np.int64)
    in_window = np.zeros(grid.shape, dtype=np.int64)
    last: list[tuple[int, int] | None] = [None] * s.swarm.uavs
    for t, pos, alive, searching in samples:
        for i in range(s.swarm.uavs):
            if not alive[i]:
                continue
            if not searching[i]:
                last[i] = None
                continue
            e, n = pos[i]
            cell = grid.cell_of(e, n) if grid.in_map(e, n) else None
            if cell is not None and cell != last[i]:
                expected[cell[1], cell[0]] += 1
                if m.window[0] <= t < m.window[1]:
                    in_window[cell[1], cell[0]] += 1
            last[i] = cell
    assert np.array_equal(m.visits_run, expected)
    assert np.array_equal(m.visits_window, in_window)
    assert sum(not row[3][found.node_id - 1] for row in samples) > 100  # it circled
    # Cv and F are those of the searchers' scans alone.
    assert m.scalars["coverage"] == pytest.approx(
        100.0 * np.count_nonzero(in_window) / in_window.size
    )
    assert m.scalars["fairness"] == pytest.approx(jain_index(in_window))

    # Counting every UAV adds only the target UAV's laps, around the target's cell, and
    # those laps would pull F down.
    every_uav.take_records(result.records)
    old = every_uav.result()
    extra = old.visits_run - m.visits_run
    tx, ty = engine.target_cells[0]
    assert extra.min() >= 0 and extra.sum() >= 10
    rows, cols = np.nonzero(extra)
    assert (np.abs(cols - tx) <= 2).all() and (np.abs(rows - ty) <= 2).all()
    assert old.window == m.window
    assert old.scalars["fairness"] < m.scalars["fairness"]
