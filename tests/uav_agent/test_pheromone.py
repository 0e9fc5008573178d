"""Grid, repel-pheromone map and TC-Pipe masks. Expected values are worked by hand."""

from __future__ import annotations

import math
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uav_agent.core.frames import merge_heard
from uav_agent.mesh.hello import Hello
from uav_agent.mesh.pheromone_map import PheromoneMapShare, WidePheromoneMapShare
from uav_agent.mobility.grid import Grid
from uav_agent.mobility.mask import (
    MaskOrientation,
    combine_masks,
    mask_rectangle,
    orientation_for_route,
)
from uav_agent.mobility.pheromone import (
    PheromoneMap,
    dequantise,
    dequantise_bits,
    dequantised_patch,
    quantise,
    quantise_bits,
)

# --- grid -------------------------------------------------------------------------------


def test_default_grid_is_60_by_60_cells() -> None:
    g = Grid()
    assert (g.nx, g.ny) == (60, 60)
    assert g.shape == (60, 60)


def test_cell_of_and_centre() -> None:
    g = Grid()
    assert g.cell_of(0.0, 0.0) == (0, 0)
    assert g.cell_of(3050.0, 199.9) == (30, 1)
    assert g.cell_of(5999.9, 5999.9) == (59, 59)
    assert g.cell_of(6000.0, 10.0) == (60, 0)  # the east edge belongs to no map cell
    assert g.cell_of(-0.1, 10.0) == (-1, 0)
    assert g.cell_centre(30, 2) == (3050.0, 250.0)


def test_in_map_is_half_open() -> None:
    g = Grid()
    assert g.in_map(0.0, 0.0)
    assert g.in_map(5999.0, 5999.0)
    assert not g.in_map(6000.0, 100.0)
    assert not g.in_map(100.0, -1.0)
    assert g.cell_in_map(59, 0) and not g.cell_in_map(60, 0) and not g.cell_in_map(0, -1)
    assert g.clamp_cell(-3, 70) == (0, 59)
    assert g.distance_to_edge(3000.0, 30.0) == 30.0


def test_grid_rejects_extent_not_multiple_of_cell() -> None:
    with pytest.raises(ValueError):
        Grid(width_m=6050.0, height_m=6000.0, cell_m=100.0)


# --- deposit, evaporation and diffusion -------------------------------------------------


def small(nx: int, ny: int, e: float = 0.1, d: float = 0.2) -> PheromoneMap:
    return PheromoneMap(Grid(nx * 100.0, ny * 100.0, 100.0), evaporation=e, diffusion=d)


def test_deposit_sets_not_adds() -> None:
    m = small(3, 3)
    m.deposit((1, 2))
    m.deposit((1, 2))
    assert m.values[2, 1] == 1.0  # [iy, ix]
    assert m.values.sum() == 1.0
    m.deposit((5, 5))  # off the map: ignored
    assert m.values.sum() == 1.0


def test_evaporate_and_diffuse_single_source_hand_worked() -> None:
    # E = 0.1, D = 0.2, so D/8 = 0.025. A lone 1.0 in the middle of a 3 x 3 map:
    # centre: 0.9 * (0.8 * 1 + 0.025 * 0) = 0.72; each of the 8 cells around it:
    # 0.9 * (0.8 * 0 + 0.025 * 1) = 0.0225.
    m = small(3, 3)
    m.deposit((1, 1))
    m.evaporate_and_diffuse(current_cell=None)
    expected = np.full((3, 3), 0.0225)
    expected[1, 1] = 0.72
    np.testing.assert_allclose(m.values, expected, rtol=0, atol=1e-15)


def test_evaporate_and_diffuse_uses_previous_map_and_zero_padding() -> None:
    # One row of 3 cells holding [1.0, 0.5, 0.0]; off-map neighbours count as 0.
    # cell 0: 0.9 * (0.8 * 1.0 + 0.025 * 0.5)       = 0.9 * 0.8125 = 0.73125
    # cell 1: 0.9 * (0.8 * 0.5 + 0.025 * (1.0 + 0)) = 0.9 * 0.425  = 0.3825
    # cell 2: 0.9 * (0.8 * 0.0 + 0.025 * 0.5)       = 0.9 * 0.0125 = 0.01125
    m = PheromoneMap(
        Grid(300.0, 100.0, 100.0), evaporation=0.1, diffusion=0.2, values=[[1.0, 0.5, 0.0]]
    )
    m.evaporate_and_diffuse()
    np.testing.assert_allclose(m.values, [[0.73125, 0.3825, 0.01125]], rtol=0, atol=1e-15)


def test_evaporate_and_diffuse_corner_loses_mass_off_map() -> None:
    # A 1.0 in the SW corner of a 3 x 3 map: it keeps 0.72, and only its 3 on-map
    # neighbours get 0.0225 each; the 5 off-map neighbours' share is lost.
    m = small(3, 3)
    m.deposit((0, 0))
    m.evaporate_and_diffuse()
    assert m.values[0, 0] == pytest.approx(0.72, abs=1e-15)
    for ix, iy in ((1, 0), (0, 1), (1, 1)):
        assert m.values[iy, ix] == pytest.approx(0.0225, abs=1e-15)
    assert m.values.sum() == pytest.approx(0.72 + 3 * 0.0225, abs=1e-14)


def test_evaporate_and_diffuse_paper_rates_and_redeposit() -> None:
    # E = D = 0.006: centre 0.994 * 0.994 = 0.988036; neighbours 0.994 * 0.006 / 8 = 0.0007455.
    m = PheromoneMap(Grid(500.0, 500.0, 100.0))
    m.deposit((2, 2))
    m.evaporate_and_diffuse()
    assert m.values[2, 2] == pytest.approx(0.988036, abs=1e-12)
    assert m.values[1, 3] == pytest.approx(0.0007455, abs=1e-12)
    assert m.values[0, 0] == 0.0
    # The UAV sits in cell (2, 2): after the step its own cell is back at 1.0.
    m.evaporate_and_diffuse(current_cell=(2, 2))
    assert m.values[2, 2] == 1.0


# --- quantisation, patches and merges ---------------------------------------------------


def test_quantise_is_floor_to_6_bits() -> None:
    assert quantise(1.0) == 63
    assert quantise(0.5) == 31  # 31.5 floors to 31: never inflate
    assert quantise(0.0) == 0
    assert quantise(1.5) == 63 and quantise(-0.2) == 0
    codes = np.arange(64, dtype=np.uint8)
    np.testing.assert_array_equal(quantise(dequantise(codes)), codes)


def test_extract_patch_centre_and_offsets() -> None:
    m = PheromoneMap(Grid())
    m.deposit((10, 20))  # centre
    m.deposit((12, 19))  # dx = +2, dy = -1
    patch = m.extract_patch((10, 20))
    assert patch.shape == (5, 5)
    assert patch[2, 2] == 63
    assert patch[1, 4] == 63  # [dy + 2, dx + 2]
    assert patch.sum() == 126


def test_extract_patch_off_map_cells_read_zero() -> None:
    m = PheromoneMap(Grid(), values=np.ones((60, 60)))
    patch = m.extract_patch((0, 59))  # NW corner: west columns and north rows are off-map
    expected = np.zeros((5, 5), dtype=np.uint8)
    expected[0:3, 2:5] = 63  # dy in -2..0, dx in 0..2
    np.testing.assert_array_equal(patch, expected)


def test_merge_patch_is_elementwise_max() -> None:
    m = PheromoneMap(Grid())
    m.deposit((30, 30))
    codes = np.zeros((5, 5), dtype=np.uint8)
    codes[2, 2] = 10  # lower than our 1.0: ignored
    codes[0, 0] = 42  # cell (28, 28)
    m.merge_patch((30, 30), codes)
    assert m.values[30, 30] == 1.0
    assert m.values[28, 28] == pytest.approx(42 / 63)
    assert m.values.sum() == pytest.approx(1.0 + 42 / 63)


def test_merge_patch_drops_off_map_part() -> None:
    m = PheromoneMap(Grid())
    codes = np.full((5, 5), 63, dtype=np.uint8)
    m.merge_patch((0, 0), codes)  # only the 3 x 3 NE quarter lands on the map
    assert m.values.sum() == pytest.approx(9.0)
    assert m.values[0:3, 0:3].min() == 1.0


def test_merge_patch_rejects_bad_codes() -> None:
    m = PheromoneMap(Grid())
    with pytest.raises(ValueError):
        m.merge_patch((5, 5), np.full((5, 5), 64))
    with pytest.raises(ValueError):
        m.merge_patch((5, 5), np.zeros((3, 3), dtype=np.uint8))


def test_merge_map_whole_map_max() -> None:
    a = small(3, 3)
    a.deposit((0, 0))
    other = np.zeros((3, 3))
    other[0, 0] = 0.3
    other[2, 1] = 0.7
    a.merge_map(other)
    assert a.values[0, 0] == 1.0
    assert a.values[2, 1] == 0.7


def test_values_view_is_read_only() -> None:
    m = small(3, 3)
    with pytest.raises(ValueError):
        m.values[0, 0] = 1.0


# --- scoring kernel and mask ------------------------------------------------------------


def test_kernel_single_cell_hand_worked() -> None:
    # (1/12) [[1,1,1],[1,4,1],[1,1,1]] around a lone 1.0: 4/12 at it, 1/12 next to it.
    m = small(5, 5)
    m.deposit((2, 2))
    s = m.scoring_map()
    assert s[2, 2] == pytest.approx(4 / 12)
    assert s[1, 1] == pytest.approx(1 / 12) and s[2, 3] == pytest.approx(1 / 12)
    assert s[0, 0] == 0.0


def test_kernel_edges_zero_padded_and_off_map_candidate_is_one() -> None:
    m = PheromoneMap(Grid(500.0, 500.0, 100.0), values=np.ones((5, 5)))
    # Interior: 12/12; corner: 4 + 3 on-map neighbours = 7/12; edge: 4 + 5 = 9/12.
    p = m.candidate_pheromone([(2, 2), (0, 0), (2, 0), (-1, 2), (2, 5)])
    np.testing.assert_allclose(p, [1.0, 7 / 12, 9 / 12, 1.0, 1.0])
    m0 = PheromoneMap(Grid(500.0, 500.0, 100.0))
    np.testing.assert_allclose(m0.candidate_pheromone([(0, 0), (5, 0)]), [0.0, 1.0])


def test_mask_zeroes_pheromone_before_smoothing() -> None:
    m = PheromoneMap(Grid(500.0, 500.0, 100.0), values=np.ones((5, 5)))
    mask = np.zeros((5, 5), dtype=np.bool_)
    mask[2, 2] = True
    # Centre cell zeroed: 8 neighbours of 1 and 4 x 0 -> 8/12. Raw map untouched.
    assert m.candidate_pheromone([(2, 2)], mask)[0] == pytest.approx(8 / 12)
    assert m.values[2, 2] == 1.0


def test_mask_rectangle_is_21_by_11_and_oriented() -> None:
    g = Grid()
    ew = mask_rectangle(g, (30, 30), MaskOrientation.EAST_WEST)
    assert ew.sum() == 21 * 11
    ys, xs = np.nonzero(ew)
    assert (xs.min(), xs.max(), ys.min(), ys.max()) == (20, 40, 25, 35)
    ns = mask_rectangle(g, (30, 30), MaskOrientation.NORTH_SOUTH)
    ys, xs = np.nonzero(ns)
    assert (xs.min(), xs.max(), ys.min(), ys.max()) == (25, 35, 20, 40)


def test_mask_rectangle_clipped_at_map_edge_and_combined() -> None:
    g = Grid()
    corner = mask_rectangle(g, (0, 0), MaskOrientation.EAST_WEST)
    assert corner.sum() == 11 * 6  # ix 0..10, iy 0..5
    both = combine_masks(
        g, [((0, 0), MaskOrientation.EAST_WEST), ((59, 59), MaskOrientation.EAST_WEST)]
    )
    assert both is not None and both.sum() == 2 * 11 * 6
    assert combine_masks(g, []) is None


def test_orientation_perpendicular_to_route() -> None:
    # A route running north-south gets a mask whose long side runs east-west.
    assert orientation_for_route((3000.0, 0.0), (3100.0, 900.0)) == MaskOrientation.EAST_WEST
    assert orientation_for_route((0.0, 0.0), (900.0, 100.0)) == MaskOrientation.NORTH_SOUTH


# --- fast paths against a straightforward reference -------------------------------------
# evaporate_and_diffuse, extract_patch and merge_patch run vectorised fast paths; these
# per-cell Python versions spell out the same IEEE operations in the same order (Python
# floats are doubles), so the maps must agree bit for bit, edges and off-map cells included.

Ref = list[list[float]]


def ref_at(p: Ref, ix: int, iy: int) -> float:
    """Zero padding: cells off the map read 0.0."""
    return p[iy][ix] if 0 <= iy < len(p) and 0 <= ix < len(p[0]) else 0.0


def ref_step(p: Ref, e: float, d: float) -> Ref:
    """P <- (1-E)((1-D) P + (D/8) sum8(P)), sum8 = 3 x 3 box sum (rows first) minus centre."""
    ny, nx = len(p), len(p[0])

    def row_sum(ix: int, iy: int) -> float:
        return (ref_at(p, ix - 1, iy) + ref_at(p, ix, iy)) + ref_at(p, ix + 1, iy)

    out = []
    for iy in range(ny):
        line = []
        for ix in range(nx):
            box = (row_sum(ix, iy - 1) + row_sum(ix, iy)) + row_sum(ix, iy + 1)
            line.append((1.0 - e) * ((1.0 - d) * p[iy][ix] + (d / 8.0) * (box - p[iy][ix])))
        out.append(line)
    return out


def ref_extract(p: Ref, centre: tuple[int, int]) -> list[list[int]]:
    cx, cy = centre
    return [
        [
            math.floor(min(max(ref_at(p, cx + dx, cy + dy), 0.0), 1.0) * 63 + 1e-9)
            for dx in range(-2, 3)
        ]
        for dy in range(-2, 3)
    ]


def ref_merge(p: Ref, centre: tuple[int, int], codes: list[list[int]]) -> None:
    cx, cy = centre
    for dy in range(-2, 3):
        for dx in range(-2, 3):
            ix, iy = cx + dx, cy + dy
            if 0 <= iy < len(p) and 0 <= ix < len(p[0]):
                p[iy][ix] = max(p[iy][ix], codes[dy + 2][dx + 2] / 63)


def ref_deposit(p: Ref, cell: tuple[int, int]) -> None:
    ix, iy = cell
    if 0 <= iy < len(p) and 0 <= ix < len(p[0]):
        p[iy][ix] = 1.0


def assert_bitwise_equal(actual: np.ndarray, expected: Ref | np.ndarray) -> None:
    want = np.array(expected, dtype=np.float64)
    assert actual.dtype == np.float64 and actual.shape == want.shape
    assert actual.tobytes() == want.tobytes()


def random_values(rng: np.random.Generator, ny: int, nx: int) -> np.ndarray:
    """Values in [0, 1] with exact 0s and 1s, and values on and just below code boundaries."""
    values = rng.random((ny, nx)) ** rng.choice([1.0, 4.0, 30.0])
    pick = rng.random((ny, nx))
    k = rng.integers(0, 64, (ny, nx)) / 63
    values = np.where(pick < 0.1, 0.0, values)
    values = np.where((pick >= 0.1) & (pick < 0.2), 1.0, values)
    values = np.where((pick >= 0.2) & (pick < 0.3), k, values)
    return np.where((pick >= 0.3) & (pick < 0.4), np.nextafter(k, 0.0), values)


def run_against_reference(
    rng: np.random.Generator, nx: int, ny: int, e: float, d: float, n_ops: int
) -> None:
    values = random_values(rng, ny, nx)
    m = PheromoneMap(Grid(nx * 100.0, ny * 100.0, 100.0), evaporation=e, diffusion=d, values=values)
    ref: Ref = values.tolist()
    for _ in range(n_ops):
        op = rng.integers(0, 5)
        cell = (int(rng.integers(-4, nx + 4)), int(rng.integers(-4, ny + 4)))  # off-map too
        if op == 0:
            m.evaporate_and_diffuse()
            ref = ref_step(ref, e, d)
        elif op == 1:
            m.evaporate_and_diffuse(cell)
            ref = ref_step(ref, e, d)
            ref_deposit(ref, cell)
        elif op == 2:
            m.deposit(cell)
            ref_deposit(ref, cell)
        elif op == 3:
            patch = m.extract_patch(cell)
            assert patch.dtype == np.uint8 and patch.shape == (5, 5)
            assert patch.tolist() == ref_extract(ref, cell)
        else:
            codes = rng.integers(0, 64, (5, 5))
            codes[rng.random((5, 5)) < 0.3] = 0
            arr = codes.astype(np.uint8) if rng.random() < 0.8 else codes  # uint8 or int64
            m.merge_patch(cell, arr)
            ref_merge(ref, cell, codes.tolist())
        assert_bitwise_equal(m.values, ref)


rates = st.sampled_from([0.0, 0.006, 0.1, 0.5, 1.0]) | st.floats(0.0, 1.0)


@settings(max_examples=200, deadline=None)
@given(
    nx=st.integers(1, 9),
    ny=st.integers(1, 9),
    e=rates,
    d=rates,
    seed=st.integers(0, 2**32 - 1),
)
def test_fast_paths_match_reference_on_small_maps(
    nx: int, ny: int, e: float, d: float, seed: int
) -> None:
    run_against_reference(np.random.default_rng(seed), nx, ny, e, d, n_ops=30)


@pytest.mark.parametrize("seed", [1, 2])
def test_fast_paths_match_reference_on_the_default_map(seed: int) -> None:
    run_against_reference(np.random.default_rng(seed), 60, 60, 0.006, 0.006, n_ops=40)


def test_extract_and_merge_at_every_edge_position_match_reference() -> None:
    rng = np.random.default_rng(3)
    nx, ny = 8, 7
    values = random_values(rng, ny, nx)
    for cx in range(-3, nx + 3):
        for cy in range(-3, ny + 3):
            m = PheromoneMap(Grid(nx * 100.0, ny * 100.0, 100.0), values=values)
            ref: Ref = values.tolist()
            assert m.extract_patch((cx, cy)).tolist() == ref_extract(ref, (cx, cy))
            codes = rng.integers(0, 64, (5, 5))
            m.merge_patch((cx, cy), codes.astype(np.uint8))
            ref_merge(ref, (cx, cy), codes.tolist())
            assert_bitwise_equal(m.values, ref)


def test_numpy_integer_centres_take_the_general_path() -> None:
    rng = np.random.default_rng(4)
    values = random_values(rng, 60, 60)
    centres: list[Any] = [(np.int64(30), np.int64(30)), (np.int32(1), 58), (np.uint8(3), 4)]
    for centre in centres:
        m = PheromoneMap(Grid(), values=values)
        ref: Ref = values.tolist()
        cell = (int(centre[0]), int(centre[1]))
        assert m.extract_patch(centre).tolist() == ref_extract(ref, cell)
        codes = rng.integers(0, 64, (5, 5))
        m.merge_patch(centre, codes.astype(np.uint8))
        ref_merge(ref, cell, codes.tolist())
        assert_bitwise_equal(m.values, ref)


def test_merge_patch_range_check_covers_the_off_map_part() -> None:
    m = PheromoneMap(Grid())
    codes = np.zeros((5, 5), dtype=np.uint8)
    codes[0, 0] = 64  # cell (-2, -2) of a patch centred on (0, 0): off the map
    with pytest.raises(ValueError, match=r"^merge_patch: codes must lie in 0\.\.63$"):
        m.merge_patch((0, 0), codes)
    with pytest.raises(ValueError, match=r"^merge_patch: codes must lie in 0\.\.63$"):
        m.merge_patch((-10, -10), codes)  # entirely off the map: still checked
    assert m.values.sum() == 0.0


def test_evaporate_makes_a_new_array_and_maps_share_no_state() -> None:
    rng = np.random.default_rng(6)
    va, vb = random_values(rng, 60, 60), random_values(rng, 60, 60)
    a, b = PheromoneMap(Grid(), values=va), PheromoneMap(Grid(), values=vb)
    small_map = PheromoneMap(Grid(300.0, 200.0, 100.0), values=random_values(rng, 2, 3))
    ref_small: Ref = small_map.values.tolist()
    before = a.values
    ref_a: Ref = va.tolist()
    ref_b: Ref = vb.tolist()
    for _ in range(3):  # interleaved, and with another shape in between
        a.evaporate_and_diffuse((5, 5))
        small_map.evaporate_and_diffuse()
        b.evaporate_and_diffuse()
        ref_a = ref_step(ref_a, 0.006, 0.006)
        ref_deposit(ref_a, (5, 5))
        ref_b = ref_step(ref_b, 0.006, 0.006)
        ref_small = ref_step(ref_small, 0.006, 0.006)
    assert_bitwise_equal(before, va)  # the old view still shows the old map
    assert a.values.flags.c_contiguous and not np.shares_memory(a.values, b.values)
    assert_bitwise_equal(a.values, ref_a)
    assert_bitwise_equal(b.values, ref_b)
    assert_bitwise_equal(small_map.values, ref_small)


def test_maps_stepped_on_several_threads_match_reference() -> None:
    rng = np.random.default_rng(7)
    starts = [random_values(rng, 60, 60) for _ in range(4)]

    def run(values: np.ndarray) -> np.ndarray:
        m = PheromoneMap(Grid(), values=values)
        for _ in range(20):
            m.evaporate_and_diffuse((30, 30))
        return np.array(m.values)

    with ThreadPoolExecutor(max_workers=4) as pool:
        results = list(pool.map(run, starts))
    for values, got in zip(starts, results, strict=True):
        ref: Ref = values.tolist()
        for _ in range(20):
            ref = ref_step(ref, 0.006, 0.006)
            ref_deposit(ref, (30, 30))
        assert_bitwise_equal(got, ref)


@pytest.mark.parametrize("seed", range(6))
def test_smoothed_at_is_bitwise_the_scoring_map_at_each_cell(seed: int) -> None:
    # smoothed_at smooths only the cells asked for; it must give scoring_map's very floats
    # (interior, edges, corners, off the map; with and without a mask; maps under 3 cells).
    rng = np.random.default_rng(100 + seed)
    for nx, ny in [(60, 60), (1, 1), (2, 3), (3, 2), (5, 4)]:
        m = PheromoneMap(Grid(100.0 * nx, 100.0 * ny, 100.0), values=random_values(rng, ny, nx))
        m.evaporate_and_diffuse((0, 0))
        cells = [(x, y) for x in range(-2, nx + 2) for y in range(-2, ny + 2)]
        if nx == 60:
            cells = [cells[int(k)] for k in rng.integers(0, len(cells), 400)]
        for mask in (None, rng.random((ny, nx)) < 0.4):
            scored = m.scoring_map(mask)
            want = np.array(
                [scored[y, x] if 0 <= x < nx and 0 <= y < ny else 1.0 for x, y in cells]
            )
            assert_bitwise_equal(np.array(m.smoothed_at(cells, mask)), want)
            assert_bitwise_equal(m.candidate_pheromone(cells, mask), want)


def test_smoothed_at_rejects_a_mask_of_the_wrong_shape() -> None:
    m = PheromoneMap(Grid(500.0, 500.0, 100.0))
    with pytest.raises(ValueError, match="mask shape"):
        m.smoothed_at([(1, 1)], np.zeros((4, 5), dtype=np.bool_))


# --- deferred patch merges --------------------------------------------------------------
# Merges are queued and applied by the next read: every read (and every change other than
# deposit) must see them. Each test reads through one method only, with merges pending.


def eager_after_merges(
    values: np.ndarray, merges: list[tuple[tuple[int, int], list[list[int]]]]
) -> Ref:
    ref: Ref = values.tolist()
    for centre, codes in merges:
        ref_merge(ref, centre, codes)
    return ref


def pending_map(seed: int, n_merges: int = 6) -> tuple[PheromoneMap, Ref, np.ndarray]:
    """A default-grid map with ``n_merges`` merges queued (interior, edges, off the map,
    overlapping, through each merge entry point), its eager reference, its start values."""
    rng = np.random.default_rng(seed)
    values = random_values(rng, 60, 60)
    m = PheromoneMap(Grid(), values=values)
    centres = [(30, 30), (31, 29), (0, 0), (59, 30), (-2, 10), (70, 70), (30, 30), (1, 58)]
    merges = []
    for k in range(n_merges):
        centre = centres[k % len(centres)]
        codes = rng.integers(0, 64, (5, 5))
        if k % 3 == 0:
            m.merge_patch(centre, codes.astype(np.uint8))
        elif k % 3 == 1:
            m.merge_dequantised(centre, dequantised_patch(tuple(codes.ravel().tolist())))
        else:
            hello = Hello(
                1, 0.0, (0.0, 0.0), (0.0, 0.0), centre, tuple(codes.ravel().tolist()), 1, 50.0, 0
            )
            merge_heard(m, hello, False, Counter())
        merges.append((centre, codes.tolist()))
    return m, eager_after_merges(values, merges), values


def eager_map(ref: Ref) -> PheromoneMap:
    return PheromoneMap(Grid(), values=np.array(ref))


CELLS = [(30, 30), (0, 0), (59, 31), (29, 28), (-1, 5), (60, 60), (32, 32)]


def read_values(m: PheromoneMap) -> Any:
    return np.array(m.values)


def read_value(m: PheromoneMap) -> Any:
    return np.array([m.value(c) for c in CELLS if 0 <= c[0] < 60 and 0 <= c[1] < 60])


def read_extract(m: PheromoneMap) -> Any:
    return np.array([m.extract_patch(c) for c in CELLS]).astype(np.float64)


def read_scoring(m: PheromoneMap) -> Any:
    return m.scoring_map()


def read_scoring_masked(m: PheromoneMap) -> Any:
    mask = np.zeros((60, 60), dtype=np.bool_)
    mask[28:33, 0:40] = True
    return m.scoring_map(mask)


def read_smoothed(m: PheromoneMap) -> Any:
    return np.array(m.smoothed_at(CELLS))


def read_candidates(m: PheromoneMap) -> Any:
    return m.candidate_pheromone(CELLS)


def read_copy(m: PheromoneMap) -> Any:
    return np.array(m.copy().values)


def read_after_evaporate(m: PheromoneMap) -> Any:
    m.evaporate_and_diffuse((30, 30))
    return np.array(m.values)


def read_after_merge_map(m: PheromoneMap) -> Any:
    other = np.full((60, 60), 0.25)
    other[0, 0] = 2.0
    m.merge_map(other)
    return np.array(m.values)


def read_after_deposit(m: PheromoneMap) -> Any:
    for c in CELLS:  # deposit does not apply the queue: it commutes with it
        m.deposit(c)
    return np.array(m.values)


READS = [
    read_values,
    read_value,
    read_extract,
    read_scoring,
    read_scoring_masked,
    read_smoothed,
    read_candidates,
    read_copy,
    read_after_evaporate,
    read_after_merge_map,
    read_after_deposit,
]


@pytest.mark.parametrize("read", READS, ids=lambda f: f.__name__)
@pytest.mark.parametrize("n_merges", [1, 2, 8])
def test_every_read_sees_the_pending_merges(read: Any, n_merges: int) -> None:
    for seed in range(3):
        m, ref, _ = pending_map(seed, n_merges)
        assert_bitwise_equal(read(m), read(eager_map(ref)))


def test_a_read_makes_no_difference_to_what_follows() -> None:
    # Reading applies the queue once: a second read, more merges, then reads agree.
    m, ref, _ = pending_map(11, 5)
    assert_bitwise_equal(m.values, ref)
    assert_bitwise_equal(m.values, ref)
    codes = np.full((5, 5), 63, dtype=np.uint8)
    m.merge_patch((10, 10), codes)
    ref_merge(ref, (10, 10), codes.tolist())
    assert m.value((10, 10)) == 1.0
    assert_bitwise_equal(m.values, ref)


def test_a_copy_is_independent_of_merges_pending_on_the_original() -> None:
    m = PheromoneMap(Grid())
    c = m.copy()
    m.merge_patch((20, 20), np.full((5, 5), 63, dtype=np.uint8))
    c.merge_patch((40, 40), np.full((5, 5), 63, dtype=np.uint8))
    assert m.values[20, 20] == 1.0 and m.values[40, 40] == 0.0
    assert c.values[40, 40] == 1.0 and c.values[20, 20] == 0.0


def test_many_merges_without_a_read_match_the_reference() -> None:
    # More merges than the queue holds, many on the same cells: applied in order, exactly.
    rng = np.random.default_rng(12)
    values = random_values(rng, 60, 60)
    m = PheromoneMap(Grid(), values=values)
    merges = []
    for _ in range(300):
        centre = (int(rng.integers(-3, 10)), int(rng.integers(-3, 10)))
        codes = rng.integers(0, 64, (5, 5))
        m.merge_dequantised(centre, dequantised_patch(tuple(codes.ravel().tolist())))
        merges.append((centre, codes.tolist()))
    assert_bitwise_equal(m.values, eager_after_merges(values, merges))


def test_deferred_merges_treat_signed_zeros_as_eager_merges_do() -> None:
    # Where the map holds -0.0 and a patch 0.0, the result is whichever np.maximum picks:
    # the queue must pick the same, so compare with np.maximum on the window itself.
    values = np.zeros((60, 60))
    values[5:10, 5:10] = -0.0
    values[6, 6] = 0.5
    m = PheromoneMap(Grid(), values=values)
    want = np.clip(values, 0.0, 1.0)
    for _ in range(3):
        m.merge_patch((7, 7), np.zeros((5, 5), dtype=np.uint8))
        window = want[5:10, 5:10]
        np.maximum(window, dequantise(np.zeros((5, 5), dtype=np.uint8)), out=window)
    assert_bitwise_equal(m.values, want)


def test_merge_dequantised_with_numpy_centres_matches_reference() -> None:
    rng = np.random.default_rng(13)
    values = random_values(rng, 60, 60)
    centres: list[Any] = [(np.int64(30), np.int64(30)), (np.int32(1), 58), (np.uint8(3), 4)]
    for centre in centres:
        m = PheromoneMap(Grid(), values=values)
        m.merge_patch((31, 31), np.full((5, 5), 40, dtype=np.uint8))  # pending, then eager
        codes = rng.integers(0, 64, (5, 5))
        m.merge_dequantised(centre, dequantised_patch(tuple(codes.ravel().tolist())))
        ref: Ref = values.tolist()
        ref_merge(ref, (31, 31), np.full((5, 5), 40).tolist())
        ref_merge(ref, (int(centre[0]), int(centre[1])), codes.tolist())
        assert_bitwise_equal(m.values, ref)


def test_a_fortran_ordered_start_map_still_merges() -> None:
    # The queue is applied through a flat view of the map: the map must be C-ordered.
    values = np.asfortranarray(random_values(np.random.default_rng(14), 60, 60))
    m = PheromoneMap(Grid(), values=values)
    codes = np.full((5, 5), 63, dtype=np.uint8)
    m.merge_patch((10, 20), codes)
    ref: Ref = values.tolist()
    ref_merge(ref, (10, 20), codes.tolist())
    assert_bitwise_equal(m.values, ref)


@settings(max_examples=150, deadline=None)
@given(nx=st.integers(1, 9), ny=st.integers(1, 9), seed=st.integers(0, 2**32 - 1))
def test_merges_piled_up_between_reads_match_reference(nx: int, ny: int, seed: int) -> None:
    # As run_against_reference, but with runs of merges and deposits between reads, and
    # each read through one (random) method.
    rng = np.random.default_rng(seed)
    grid = Grid(nx * 100.0, ny * 100.0, 100.0)
    values = random_values(rng, ny, nx)
    m = PheromoneMap(grid, evaporation=0.1, diffusion=0.2, values=values)
    ref: Ref = values.tolist()
    for _ in range(40):
        op = rng.integers(0, 8)
        cell = (int(rng.integers(-4, nx + 4)), int(rng.integers(-4, ny + 4)))
        if op <= 3:
            codes = rng.integers(0, 64, (5, 5))
            m.merge_dequantised(cell, dequantised_patch(tuple(codes.ravel().tolist())))
            ref_merge(ref, cell, codes.tolist())
        elif op == 4:
            m.deposit(cell)
            ref_deposit(ref, cell)
        elif op == 5:
            m.evaporate_and_diffuse(cell)
            ref = ref_step(ref, 0.1, 0.2)
            ref_deposit(ref, cell)
        elif op == 6:
            assert m.extract_patch(cell).tolist() == ref_extract(ref, cell)
        else:
            cells = [(x, y) for x in range(-1, nx + 1) for y in range(-1, ny + 1)]
            fresh = PheromoneMap(grid, values=np.array(ref))
            assert_bitwise_equal(np.array(m.smoothed_at(cells)), np.array(fresh.smoothed_at(cells)))
    assert_bitwise_equal(m.values, ref)


def test_dequantised_patch_is_dequantise_memoised_and_read_only() -> None:
    codes = tuple(range(0, 63, 2)[:25])
    patch = dequantised_patch(codes)
    want = dequantise(np.array(codes).reshape(5, 5))
    assert_bitwise_equal(patch, want)
    assert dequantised_patch(tuple(codes)) is patch  # one look-up per distinct patch
    assert not patch.flags.writeable
    ends = dequantised_patch((0,) * 24 + (63,))
    assert ends[0, 0] == 0.0 and ends[4, 4] == 1.0


@pytest.mark.parametrize("codes", [(64,) * 25, (-1,) + (0,) * 24, (300,) * 25, (1,) * 24])
def test_dequantised_patch_rejects_bad_codes(codes: tuple[int, ...]) -> None:
    with pytest.raises(ValueError, match="dequantised_patch"):
        dequantised_patch(codes)


def test_merge_heard_merges_the_hello_patch_as_merge_patch_does() -> None:
    rng = np.random.default_rng(15)
    values = random_values(rng, 60, 60)
    heard, direct = PheromoneMap(Grid(), values=values), PheromoneMap(Grid(), values=values)
    for centre in [(30, 15), (0, 59), (58, 1), (-3, -3)]:
        patch = tuple(int(c) for c in rng.integers(0, 64, 25))
        hello = Hello(7, 1.0, (0.0, 0.0), (0.0, 0.0), centre, patch, 2, 80.0, 1)
        merge_heard(heard, hello, False, Counter())
        direct.merge_patch(centre, hello.patch_array())
    assert_bitwise_equal(heard.values, direct.values)


def test_merge_heard_merges_whole_maps_as_merge_map_does_for_every_receiver() -> None:
    # The dequantised values are kept per packet for its next receivers: each share, however
    # many maps take it, in whatever order, must merge its own values.
    rng = np.random.default_rng(16)
    shares: list[PheromoneMapShare | WidePheromoneMapShare] = []
    for k in range(12):  # more shares than are kept, so that some are worked out again
        values = random_values(rng, 60, 60)
        if k % 3 == 0:
            shares.append(PheromoneMapShare(k, 1.0, quantise(values)))
        else:
            bits = 8 if k % 3 == 1 else 16
            shares.append(WidePheromoneMapShare(k, 1.0, bits, quantise_bits(values, bits)))
    start = [random_values(rng, 60, 60) for _ in range(3)]
    heard = [PheromoneMap(Grid(), values=v) for v in start]
    direct = [PheromoneMap(Grid(), values=v) for v in start]
    order = [int(i) for i in rng.integers(0, len(shares), 60)]
    for i in order:
        share = shares[i]
        for m_heard, m_direct in zip(heard, direct, strict=True):
            merge_heard(m_heard, share, True, Counter())
            if isinstance(share, WidePheromoneMapShare):
                m_direct.merge_map(dequantise_bits(share.codes, share.bits))
            else:
                m_direct.merge_map(dequantise(share.codes))
            # After each merge: the maxima hide a wrong share's values by the end.
            assert_bitwise_equal(m_heard.values, m_direct.values)
    counters: Counter[str] = Counter()
    merge_heard(heard[0], shares[0], False, counters)
    assert counters["maps_ignored"] == 1
