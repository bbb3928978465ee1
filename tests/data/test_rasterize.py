"""The polyline rasteriser: dense, gap-free, one cell wide, clipped; masks, counts, endpoints."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from lightning_trav.data.raw.rasterize import (
    endpoint_cells,
    polyline_cells,
    trajectory_count,
    trajectory_mask,
)
from lightning_trav.geo.grid import SceneGrid

GRID = SceneGrid("EPSG:32633", 500_000.0, 5_000_100.0, 1.0, 100, 80)  # 100 x 80 cells of 1 m


def _world(grid: SceneGrid, rc: np.ndarray) -> np.ndarray:
    """World xy of continuous (row, col) pixel positions."""
    return np.column_stack([grid.x0 + rc[:, 1] * grid.res, grid.y0 - rc[:, 0] * grid.res])


def _chebyshev_steps(rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    return np.abs(np.diff(np.column_stack([rows, cols]), axis=0)).max(axis=1)


@pytest.mark.parametrize("seed", range(5))
def test_random_polyline_is_gap_free_and_covers_vertices(seed: int) -> None:
    rng = np.random.default_rng(seed)
    rc = np.column_stack([rng.uniform(0, GRID.height, 30), rng.uniform(0, GRID.width, 30)])
    rows, cols = polyline_cells(GRID, _world(GRID, rc))
    steps = _chebyshev_steps(rows, cols)
    assert steps.min() == 1 and steps.max() == 1  # 8-connected, no repeats
    assert GRID.contains_cell(rows, cols).all()
    cells = set(zip(rows.tolist(), cols.tolist()))
    for r, c in np.floor(rc).astype(int):
        assert (r, c) in cells
    assert (rows[0], cols[0]) == tuple(np.floor(rc[0]).astype(int))
    assert (rows[-1], cols[-1]) == tuple(np.floor(rc[-1]).astype(int))


def test_straight_lines_are_exact_and_one_cell_wide() -> None:
    # horizontal along row 10 from col 2 to col 50
    rows, cols = polyline_cells(GRID, _world(GRID, np.array([[10.5, 2.5], [10.5, 50.5]])))
    assert rows.tolist() == [10] * 49 and cols.tolist() == list(range(2, 51))
    # 45-degree diagonal: exactly one cell per row
    rows, cols = polyline_cells(GRID, _world(GRID, np.array([[0.5, 0.5], [60.5, 60.5]])))
    assert rows.tolist() == list(range(61)) and cols.tolist() == list(range(61))
    # shallow slope: max(|drow|, |dcol|) + 1 cells, the minimum for an 8-connected chain
    rows, cols = polyline_cells(GRID, _world(GRID, np.array([[5.5, 3.5], [30.5, 90.5]])))
    assert len(rows) == 88
    assert _chebyshev_steps(rows, cols).max() == 1


def test_clipping_keeps_only_in_grid_cells() -> None:
    rc = np.array([[40.5, -30.0], [40.5, 130.0]])  # crosses the whole grid and beyond
    rows, cols = polyline_cells(GRID, _world(GRID, rc))
    assert cols.tolist() == list(range(GRID.width)) and set(rows.tolist()) == {40}
    rows, cols = polyline_cells(GRID, _world(GRID, np.array([[-50.0, -50.0], [-10.0, 200.0]])))
    assert len(rows) == 0


def test_mask_count_and_endpoints() -> None:
    a = _world(GRID, np.array([[10.5, 10.5], [10.5, 90.5]]))
    b = _world(GRID, np.array([[0.5, 50.5], [79.5, 50.5]]))
    loop = _world(GRID, np.array([[20.5, 5.5], [20.5, 40.5], [20.5, 5.5]]))  # drives back over itself
    mask = trajectory_mask(GRID, a)
    assert mask.dtype == np.uint8 and mask.shape == GRID.shape and mask.sum() == 81
    count = trajectory_count([a, {"xy": b}, loop], GRID)
    assert count.dtype == np.uint16 and count.shape == GRID.shape
    assert count[10, 50] == 2 and count[10, 20] == 1 and count[40, 50] == 1
    assert count[20, 5:41].tolist() == [1] * 36  # a trajectory counts once per cell
    assert count.sum() == 81 + 80 + 36  # the crossing cell holds 2
    assert endpoint_cells(GRID, a) == ((10, 10), (10, 90))
    with pytest.raises(ValueError):
        endpoint_cells(GRID, _world(GRID, np.array([[-5.0, -5.0], [-6.0, -9.0]])))


def test_nan_points_are_ignored_and_bad_shapes_rejected() -> None:
    xy = _world(GRID, np.array([[5.5, 5.5], [np.nan, np.nan], [5.5, 15.5]]))
    rows, cols = polyline_cells(GRID, xy)
    assert cols.tolist() == list(range(5, 16)) and set(rows.tolist()) == {5}
    with pytest.raises(ValueError):
        polyline_cells(GRID, np.zeros(4))


def test_imports_without_torch() -> None:
    code = (
        "import sys; sys.modules['torch'] = None\n"
        "import lightning_trav.data.raw.rasterize, lightning_trav.data.raw.traces, lightning_trav.data.raw.osm\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
