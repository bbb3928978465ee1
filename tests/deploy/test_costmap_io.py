"""Costmap GeoTIFFs and the nav2 uint8 coding."""

from __future__ import annotations

import numpy as np
import rasterio
from rasterio.crs import CRS

from lightning_trav.geo.grid import SceneGrid
from lightning_trav.runtime.costmap_io import cost_to_nav2, read_costmap, write_costmaps


def test_nav2_coding() -> None:
    c = np.array([[0.0, 1e-6, 0.5, 0.999], [1.0, np.nan, 0.25, 1.0]], np.float32)
    codes = cost_to_nav2(c)
    assert codes.tolist() == [[0, 1, 126, 252], [254, 255, 63, 254]]
    unk = np.zeros_like(c, bool)
    unk[0, 0] = True
    assert cost_to_nav2(c, unknown=unk)[0, 0] == 255
    big = np.zeros((9, 9), np.float32)
    big[4, 4] = 1.0
    ins = cost_to_nav2(big, inscribed_cells=1.5)
    assert ins[4, 4] == 254 and ins[4, 5] == 253 and ins[5, 5] == 253 and ins[4, 6] == 0


def test_write_read_round_trip(tmp_path) -> None:
    grid = SceneGrid(CRS.from_epsg(26910), 500_000.0, 4_900_000.0, 1.0, 20, 10)
    c = np.random.default_rng(0).random((10, 20)).astype(np.float32)
    f, u = write_costmaps(tmp_path, c, grid)
    back, g = read_costmap(f)
    assert g == grid and np.array_equal(back, c)
    back8, _ = read_costmap(u)
    assert np.nanmax(np.abs(back8 - c)) <= 1 / 252 + 1e-6


def test_costmaps_are_cloud_optimised(tmp_path) -> None:
    grid = SceneGrid(CRS.from_epsg(26910), 500_000.0, 4_900_000.0, 1.0, 1024, 600)
    c = np.random.default_rng(1).random(grid.shape).astype(np.float32)
    c[:50, :50] = np.nan
    for path in write_costmaps(tmp_path, c, grid):
        with rasterio.open(path) as src:
            assert src.tags(ns="IMAGE_STRUCTURE")["LAYOUT"] == "COG"
            assert src.block_shapes == [(256, 256)] and src.overviews(1) == [2, 4]
            assert src.crs == grid.crs and src.profile["compress"] == "deflate"
    back, g = read_costmap(tmp_path / "costmap.tif")
    assert g == grid and np.array_equal(back, c, equal_nan=True)
