"""The foam-pad lattice kernels against brute force: covered counts and the margin's decisions."""
from __future__ import annotations

import numpy as np
import pytest

from cadgrasp.families.sponge.lattice import TOL_MM, CoverageCounter


def brute_shares(heights: np.ndarray, starts: np.ndarray, level: np.ndarray, nw: int, nh: int, dp: float):
    """Covered share of each window, cell by cell: cells at or above its level less d_p."""
    return np.array([(heights[i:i + nw, j:j + nh] >= lv - dp - TOL_MM).mean() for (i, j), lv in zip(starts, level)])


def stepped_lattice(rng, shape=(90, 70)):
    """A plane (heights near 0, float32-like noise) with a raised block, a sunk pocket, a ramp
    whose heights run through every threshold, and misses (-inf)."""
    heights = rng.normal(0.0, 1e-4, size=shape)
    heights[10:30, 40:60] = 3.0
    heights[50:75, 5:25] = -2.5
    heights[:, 62:] = np.linspace(-6.0, 1.0, shape[0])[:, None] + rng.normal(0.0, 1e-3, size=(shape[0], shape[1] - 62))
    heights[80:, :] = -np.inf
    return heights


@pytest.mark.parametrize("need", [0.3, 0.6, 0.9])
def test_reaches_decides_every_window_as_its_exact_count(need):
    rng = np.random.default_rng(7)
    heights = stepped_lattice(rng)
    nw, nh, dp = 12, 9, 4.0
    starts = np.column_stack([rng.integers(0, heights.shape[0] - nw + 1, 400),
                              rng.integers(0, heights.shape[1] - nh + 1, 400)])
    level = np.round(rng.uniform(0.0, dp, 400), 3)
    level[:100] = 0.001  # many windows at one level, as on a flat face
    exact = brute_shares(heights, starts, level, nw, nh, dp)
    counter = CoverageCounter(heights, nw, nh, dp, spread=3)
    assert np.array_equal(counter.reaches(starts, level, need), exact >= need - 1e-9)
    # Windows whose share is exactly the need (ties) are decided as the count decides them.
    tie = np.flatnonzero(np.isclose(exact, exact[np.argmin(np.abs(exact - need))]))
    assert np.array_equal(counter.reaches(starts[tie], level[tie], float(exact[tie[0]])),
                          np.ones(len(tie), dtype=bool))


def test_coverage_counts_as_brute_force_after_reaches_on_the_same_counter():
    rng = np.random.default_rng(11)
    heights = stepped_lattice(rng)
    nw, nh, dp = 10, 10, 3.0
    starts = np.column_stack([rng.integers(0, 81, 300), rng.integers(0, 61, 300)])
    level = np.round(rng.uniform(0.0, dp, 300), 3)
    counter = CoverageCounter(heights, nw, nh, dp, spread=2)
    counter.reaches(starts[:150], level[:150], 0.5)
    assert np.array_equal(counter.coverage(starts, level), brute_shares(heights, starts, level, nw, nh, dp))


def test_coverage_counts_few_windows_per_level_cell_by_cell_as_a_table_would():
    rng = np.random.default_rng(5)
    heights = stepped_lattice(rng)
    nw, nh, dp = 8, 11, 2.0
    starts = np.column_stack([rng.integers(0, 83, 60), rng.integers(0, 60, 60)])
    level = np.round(rng.uniform(0.0, dp, 60), 3)   # nearly one level per window: counted directly
    counter = CoverageCounter(heights, nw, nh, dp, spread=2)
    keys = counter._covering_heights(heights, np.sort(level) - dp - TOL_MM)
    assert np.array_equal(counter._direct(starts, np.full(len(starts), keys[0])),
                          brute_shares(heights, starts, np.full(len(starts), np.sort(level)[0]), nw, nh, dp))
    assert np.array_equal(counter.coverage(starts, level), brute_shares(heights, starts, level, nw, nh, dp))


def test_ring_margin_tests_each_node_shift_once_with_the_margin_of_every_shift_tested():
    from cadgrasp.families.sponge.curved import _ring_margin, _window

    rng = np.random.default_rng(2)
    pad_nodes, nw, nh, dp, need = 2, 12, 12, 1.0, 0.55
    grid = np.where(rng.random((40, nw + 2 * pad_nodes, nh + 2 * pad_nodes)) < 0.4, -np.inf, 0.0)
    grid[::7, 0, :] = 3.0   # a wall along one side of every seventh grid
    radii = np.array([1.0, 2.0, 3.0])
    dirs = [(1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1)]
    rings = np.array([[(0, 0)] * 8, [d if k % 2 == 0 else (0, 0) for k, d in enumerate(dirs)],
                      [(2 * a, 2 * b) for a, b in dirs]])
    expected = np.zeros(len(grid))
    for b in range(len(grid)):   # every shift of every ring, ring by ring
        for radius, ring in zip(radii, rings):
            tops, covers = zip(*[_window(grid[b:b + 1], di, dj, pad_nodes, nw, nh, dp) for di, dj in ring])
            if not all(t[0] <= dp + TOL_MM and c[0] >= need - 1e-9 for t, c in zip(tops, covers)):
                break
            expected[b] = radius
    reached = _ring_margin(grid, radii, rings, pad_nodes, nw, nh, dp, need)
    assert np.array_equal(reached, expected)
    assert len(set(reached)) > 1


@pytest.mark.parametrize("size", [(110.0, 110.0), (60.0, 25.0)])
def test_curved_lattice_casts_every_node_a_rotation_reads_and_no_other(size):
    from cadgrasp.families.planning import PlanOptions
    from cadgrasp.families.sponge.curved import _CurvedLattice
    from cadgrasp.tools import parse_tool

    pad = parse_tool({"name": "pad", "type": "sponge", "width_mm": size[0], "height_mm": size[1],
                      "penetration_mm": 10.0, "min_coverage": 0.5})
    lattice = _CurvedLattice.of(pad, PlanOptions(), pad.rotations_deg())
    read = np.zeros((lattice.side, lattice.side), dtype=bool)
    for ia, ib in lattice.index_maps:
        read[ia, ib] = True
    read[lattice.n, lattice.n] = True
    cast = lattice.cast.reshape(lattice.side, lattice.side)
    # The nodes of the casting disk (those beyond it read as misses, as they always did) that a
    # rotation's grid reads, and only those.
    disk = np.hypot(*lattice.offsets.T).reshape(cast.shape) <= (pad.footprint_radius_mm()
                                                               + (lattice.pad_nodes + 1) * lattice.h + 1e-9)
    assert np.array_equal(cast, read & disk)
    assert cast.sum() < disk.sum()


def test_float32_below_is_the_nearest_float32_at_or_below_each_value():
    from cadgrasp.families.sponge.lattice import _float32_below

    rng = np.random.default_rng(4)
    values = np.concatenate([rng.normal(0.0, 10.0, 500), [np.inf, -np.inf, 0.0, 0.5, -1e-4, 13.95]])
    low = _float32_below(values.copy())
    assert low.dtype == np.float32
    assert np.all(low.astype(np.float64) <= values)
    # Nothing float32 lies between: the next float32 up is above the value (or the value is exact).
    exact = low.astype(np.float64) == values
    assert np.all(np.nextafter(low[~exact], np.float32(np.inf)).astype(np.float64) > values[~exact])
    assert exact[-6:-2].all() and not exact[-1]
