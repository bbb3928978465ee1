"""Route metrics on hand-made routes: a straight route against a detour."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
from rasterio.crs import CRS

from lightning_trav.geo.grid import SceneGrid
from lightning_trav.planning import (
    astar,
    cells_to_world,
    path_length,
    path_mean_cost,
    world_to_cells,
)


def straight_and_detour():
    straight = np.stack([np.full(11, 5), np.arange(11)], axis=1)
    up = [(5 - i, i) for i in range(4)]  # diagonal up to row 2
    flat = [(2, i) for i in range(4, 8)]
    down = [(2 + i, 7 + i) for i in range(1, 4)] + [(5, 10)]
    detour = np.array(up + flat + down)
    return straight, detour


def test_path_length_straight_vs_detour():
    straight, detour = straight_and_detour()
    assert path_length(straight, 2.0) == pytest.approx(20.0)
    # 3 + 3 diagonals (one of them into (5, 10) is straight: (4, 9)->(5, 10) diagonal) -- count:
    steps = np.abs(np.diff(detour, axis=0)).sum(axis=1)
    expected = (np.sum(steps == 1) + math.sqrt(2) * np.sum(steps == 2)) * 2.0
    assert path_length(detour, 2.0) == pytest.approx(expected)
    assert path_length(detour, 2.0) > path_length(straight, 2.0)
    assert path_length(straight[:1], 1.0) == 0.0


def test_path_mean_cost_straight_vs_detour():
    c = np.full((11, 11), 0.2)
    c[5, :] = 0.8  # the straight route runs on a dear row
    straight, detour = straight_and_detour()
    assert path_mean_cost(c, straight) == pytest.approx(0.8)
    # Detour: its first step leaves the dear row (mean 0.5 over sqrt2), its last enters it.
    m = path_mean_cost(c, detour)
    seg = np.hypot(*np.diff(detour, axis=0).T)
    vals = c[detour[:, 0], detour[:, 1]]
    assert m == pytest.approx(float((0.5 * (vals[:-1] + vals[1:]) * seg).sum() / seg.sum()))
    assert 0.2 < m < 0.8


def test_path_mean_cost_matches_planner_objective():
    rng = np.random.default_rng(0)
    c = rng.random((30, 30)).astype(np.float32)
    p = astar(c, (0, 0), (29, 17), length_weight=0.05)
    length = path_length(p.cells, 1.0)
    assert p.cost == pytest.approx((path_mean_cost(c, p.cells) + 0.05) * length, rel=1e-12)


def test_path_mean_cost_on_jumps_and_nodata():
    c = np.zeros((5, 20))
    c[:, 10:] = 1.0
    # A jump across the grid is sampled at <= 1 cell: half the length lies on cost 1.
    m = path_mean_cost(c, np.array([[2, 0], [2, 19]]))
    assert m == pytest.approx(0.5, abs=0.06)
    c[2, 5] = np.nan
    assert np.isfinite(path_mean_cost(c, np.array([[2, 3], [2, 4], [2, 5], [2, 6], [2, 7]])))
    assert path_mean_cost(c, np.array([[2, 3], [2, 3]])) == 0.0


def test_cells_world_roundtrip():
    grid = SceneGrid(CRS.from_epsg(32617), 500000.0, 4100000.0, 0.5, 40, 30)
    cells = np.array([[0, 0], [29, 39], [10, 3]])
    xy = cells_to_world(grid, cells)
    assert xy[0].tolist() == [500000.25, 4099999.75]
    assert np.allclose(world_to_cells(grid, xy), cells)


def test_planning_imports_without_torch():
    code = "import sys; sys.modules['torch'] = None; import lightning_trav.planning as p; print(p.astar)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert out.returncode == 0, out.stderr
