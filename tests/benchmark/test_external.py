"""External costmaps: same map in another CRS/resolution scores the same; bad grids are refused."""

from __future__ import annotations

import numpy as np
import pytest
import rasterio
import rasterio.errors
from affine import Affine
from rasterio.crs import CRS
from rasterio.warp import Resampling, calculate_default_transform, reproject
from scipy.ndimage import gaussian_filter

from lightning_trav import InputError
from lightning_trav.benchmark.external import load_external_costmap, parse_costmap_spec
from lightning_trav.benchmark.protocol import evaluate_trajectory
from lightning_trav.data.scene import load_scene
from lightning_trav.geo.grid import SceneGrid
from lightning_trav.geo.raster_io import write_geotiff
from lightning_trav.planning import PlannerSettings
from lightning_trav.runtime.costmap_io import cost_to_nav2


def _smooth_cost(shape: tuple[int, int], seed: int = 3) -> np.ndarray:
    f = gaussian_filter(np.random.default_rng(seed).standard_normal(shape), 4.0)
    return (0.05 + 0.8 * (f - f.min()) / np.ptp(f)).astype(np.float32)


def _write_reprojected(path, cost: np.ndarray, grid: SceneGrid, dst_crs: CRS, res_factor: float) -> None:
    """The same costmap warped to another CRS at ``res_factor`` times the cell density."""
    left, b, r, t = grid.bounds
    tr, w, h = calculate_default_transform(grid.crs, dst_crs, grid.width, grid.height, left, b, r, t)
    w2, h2 = int(w * res_factor), int(h * res_factor)
    tr2 = tr @ Affine.scale(w / w2, h / h2)
    out = np.full((h2, w2), np.nan, np.float32)
    reproject(cost, out, src_transform=grid.transform, src_crs=grid.crs, dst_transform=tr2, dst_crs=dst_crs,
              src_nodata=np.nan, dst_nodata=np.nan, resampling=Resampling.bilinear)
    profile = {
        "driver": "GTiff",
        "width": w2,
        "height": h2,
        "count": 1,
        "dtype": "float32",
        "crs": dst_crs,
        "transform": tr2,
        "nodata": np.nan,
    }
    with rasterio.open(path, "w", **profile) as dst:
        dst.write(out, 1)


@pytest.fixture(scope="module")
def scene(prepared_scenes):
    return load_scene(min(prepared_scenes.glob("s*")), with_rgb=False)


def test_parse_spec():
    s = parse_costmap_spec("oversee=maps/{scene}_cost.tif")
    assert s.name == "oversee" and str(s.path_for("s01")) == "maps/s01_cost.tif"
    for bad in ("nonamepattern", "=x.tif", "a b=x.tif", "n="):
        with pytest.raises(InputError):
            parse_costmap_spec(bad)


def test_same_grid_reads_exactly(tmp_path, scene):
    cost = _smooth_cost(scene.grid.shape)
    write_geotiff(tmp_path / "c.tif", cost, scene.grid, nodata=np.nan)
    np.testing.assert_array_equal(load_external_costmap(tmp_path / "c.tif", scene.grid), cost)


@pytest.mark.parametrize("dst,factor", [(CRS.from_epsg(4326), 2.0), (CRS.from_epsg(3857), 0.8)])
def test_other_crs_and_resolution_give_the_same_results(tmp_path, scene, dst, factor):
    grid = scene.grid
    cost = _smooth_cost(grid.shape)
    _write_reprojected(tmp_path / "warped.tif", cost, grid, dst, factor)
    back = load_external_costmap(tmp_path / "warped.tif", grid)
    inner = (slice(3, -3), slice(3, -3))  # border cells are partly outside the warped footprint
    assert np.isfinite(back[inner]).all()
    assert np.abs(back[inner] - cost[inner]).max() < 0.05
    settings = PlannerSettings(k=4)
    for t in scene.trajectories:
        a = evaluate_trajectory(cost, grid, t, settings)
        b = evaluate_trajectory(back, grid, t, settings)
        assert a.ok and b.ok
        assert abs(a.d_frechet_m - b.d_frechet_m) < 1.0 * grid.res
        assert abs(a.r_dist - b.r_dist) < 0.05 and abs(a.r_cost - b.r_cost) < 0.1


def test_nav2_uint8_coding(tmp_path, scene):
    cost = _smooth_cost(scene.grid.shape)
    cost[10:14, 10:14] = 1.0
    codes = cost_to_nav2(cost)
    codes[0, 0] = 255
    write_geotiff(tmp_path / "n.tif", codes, scene.grid, nodata=255)
    got = load_external_costmap(tmp_path / "n.tif", scene.grid)
    assert np.isnan(got[0, 0]) and (got[10:14, 10:14] >= 1.0).all()
    ok = np.isfinite(got) & (cost < 1)
    assert np.abs(got[ok] - cost[ok]).max() < 1.0 / 252 + 1e-6


def test_no_overlap_is_refused(tmp_path, scene):
    far = SceneGrid(scene.grid.crs, scene.grid.x0 + 50_000, scene.grid.y0, scene.grid.res, 64, 64)
    write_geotiff(tmp_path / "far.tif", _smooth_cost(far.shape), far, nodata=np.nan)
    with pytest.raises(InputError, match="far.tif: does not overlap the scene"):
        load_external_costmap(tmp_path / "far.tif", scene.grid)


def test_mismatched_grid_without_crs_is_refused(tmp_path, scene):
    arr = _smooth_cost((32, 40))
    with pytest.warns(rasterio.errors.NotGeoreferencedWarning), rasterio.open(
        tmp_path / "nocrs.tif", "w", driver="GTiff", width=40, height=32, count=1, dtype="float32"
    ) as dst:
        dst.write(arr, 1)
    with pytest.raises(InputError, match="nocrs.tif: .*no CRS"):
        load_external_costmap(tmp_path / "nocrs.tif", scene.grid)


def test_bad_values_and_missing_file(tmp_path, scene):
    neg = _smooth_cost(scene.grid.shape) - 0.5
    write_geotiff(tmp_path / "neg.tif", neg, scene.grid, nodata=np.nan)
    with pytest.raises(InputError, match="neg.tif: negative cost"):
        load_external_costmap(tmp_path / "neg.tif", scene.grid)
    with pytest.raises(InputError, match="missing.tif: external costmap not found"):
        load_external_costmap(tmp_path / "missing.tif", scene.grid)
    (tmp_path / "junk.tif").write_bytes(b"not a tiff")
    with pytest.raises(InputError, match="junk.tif: not a readable GeoTIFF"):
        load_external_costmap(tmp_path / "junk.tif", scene.grid)
