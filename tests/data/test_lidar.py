"""LiDAR: LAS/LAZ reading, CRS handling (feet -> metres), G_res rule, per-cell rasters, bad files."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pyproj import CRS as PCRS
from pyproj import Transformer
from rasterio.crs import CRS

from lightning_trav import InputError
from lightning_trav.data.raw.lidar import choose_g_res, point_density, read_lidar
from lightning_trav.data.raw.lidar_raster import rasterize_points
from lightning_trav.geo.grid import SceneGrid
from tests.helpers.raw_data import write_las

UTM10 = CRS.from_epsg(26910)


def plane_points(n, size, slope_deg, azimuth_deg=30.0, seed=0, x0=500_000.0, y0=4_000_000.0):
    rng = np.random.default_rng(seed)
    x = rng.uniform(0, size, n)
    y = rng.uniform(0, size, n)
    g = math.tan(math.radians(slope_deg))
    a = math.radians(azimuth_deg)
    z = 100.0 + g * (math.cos(a) * x + math.sin(a) * y)
    return x0 + x, y0 + y, z


def _grid(x, y, res):
    return SceneGrid.from_bounds(UTM10, x.min(), y.min(), x.max(), y.max(), res)


@pytest.mark.parametrize("slope_deg", [0.0, 12.0, 35.0, 60.0])
def test_plane_slope_is_analytical(slope_deg):
    x, y, z = plane_points(40_000, 40.0, slope_deg)
    grid = _grid(x, y, 2.0)
    r = rasterize_points(x, y, z, np.full(len(x), 500, np.uint16), grid)
    valid = r["valid"].astype(bool)
    assert valid.mean() > 0.9
    err = np.abs(np.degrees(r["slope"][valid]) - slope_deg)
    assert err.max() < 1.0, err.max()
    if slope_deg == 0.0:
        assert err.max() < 1e-3


def test_vertical_wall_is_ninety_degrees():
    # total least squares: a pit wall (vertical plane) is 90 deg, where z = ax + by fitting fails
    rng = np.random.default_rng(1)
    n = 4000
    x = np.full(n, 500_001.0) + rng.normal(0, 1e-3, n)
    y = 4_000_000.0 + rng.uniform(0.01, 1.99, n)
    z = 100.0 + rng.uniform(0, 3, n)
    grid = SceneGrid(UTM10, 500_000.0, 4_000_002.0, 2.0, 1, 1)
    r = rasterize_points(x, y, z, np.ones(n), grid)
    assert r["valid"][0, 0] == 1
    assert abs(np.degrees(r["slope"][0, 0]) - 90.0) < 1.0


def test_slope_matches_eigh_oracle():
    # random rough terrain: the closed-form eigenvector equals numpy's eigh on the voxel centroids
    rng = np.random.default_rng(2)
    n = 30_000
    x = rng.uniform(0, 20, n)
    y = rng.uniform(0, 20, n)
    z = 0.3 * np.sin(x) + 0.2 * y + rng.normal(0, 0.3, n)
    grid = SceneGrid(UTM10, 0.0, 20.0, 2.0, 10, 10)
    r = rasterize_points(x, y, z, np.ones(n), grid)
    vox = 0.5
    zb = np.floor(z.min() / vox) * vox
    for row, col in [(0, 0), (3, 7), (9, 9), (5, 2)]:
        m = (np.floor(x / 2) == col) & (np.floor((20 - y) / 2) == row)
        keys = np.stack([np.floor(x[m] / vox), np.floor(y[m] / vox), np.floor((z[m] - zb) / vox)], 1)
        _, inv = np.unique(keys, axis=0, return_inverse=True)
        cent = np.stack([np.bincount(inv.ravel(), v) / np.bincount(inv.ravel()) for v in (x[m], y[m], z[m])], 1)
        _, v = np.linalg.eigh(np.cov(cent.T, bias=True))
        want = np.arccos(abs(v[2, 0]))
        assert abs(r["slope"][row, col] - want) < 1e-4
        assert r["height"][row, col] == pytest.approx(z[m].mean(), abs=1e-4)


def test_mean_height_exact_and_invalid_cells_nan():
    # 2 x 2 grid of 1 m cells: three cells with known points, one empty
    pts = {(0, 0): [1.0, 2.0, 3.0, 6.0, 8.0, 10.0], (0, 1): [5.5] * 7, (1, 0): [0.25, 0.5, 0.75, 1.0, 1.25]}
    xs, ys, zs = [], [], []
    rng = np.random.default_rng(3)
    for (row, col), heights in pts.items():
        for h in heights:
            xs.append(col + rng.uniform(0.05, 0.95))
            ys.append(2.0 - row - rng.uniform(0.05, 0.95))
            zs.append(h)
    grid = SceneGrid(UTM10, 0.0, 2.0, 1.0, 2, 2)
    r = rasterize_points(np.array(xs), np.array(ys), np.array(zs), np.arange(len(xs)), grid, voxel=0.25,
                         min_cell_points=5)
    assert r["count"].tolist() == [[6, 7], [5, 0]]
    assert r["height"][0, 0] == pytest.approx(np.mean(pts[(0, 0)]), abs=1e-6)
    assert r["height"][1, 0] == pytest.approx(0.75, abs=1e-6)
    # an empty cell and a cell of one voxel column are invalid and NaN everywhere, never zero
    assert r["valid"][1, 1] == 0
    for name in ("height", "slope", "inv_intensity"):
        assert np.isnan(r[name][1, 1])
    assert r["valid"][0, 0] == 1 and r["valid"][1, 0] == 1


def test_too_few_points_invalid():
    x, y, z = plane_points(400, 10.0, 5.0)  # 4 pts/m2 -> 4 per 1 m cell
    grid = _grid(x, y, 1.0)
    r = rasterize_points(x, y, z, np.ones(len(x)), grid, min_cell_points=8)
    few = r["count"] < 8
    assert few.any()
    assert not r["valid"][few].any()
    assert np.isnan(r["height"][few]).all()


def test_collinear_voxels_invalid():
    n = 50
    x = 0.1 + np.linspace(0, 1.8, n)  # a line of points along x at constant y and z
    y = np.full(n, 1.0)
    z = np.full(n, 3.0)
    grid = SceneGrid(UTM10, 0.0, 2.0, 2.0, 1, 1)
    r = rasterize_points(x, y, z, np.ones(n), grid)
    assert r["count"][0, 0] == n and r["valid"][0, 0] == 0


def test_inverted_intensity_normalised():
    grid = SceneGrid(UTM10, 0.0, 1.0, 1.0, 3, 1)
    rng = np.random.default_rng(4)
    xs, ys, zs, it = [], [], [], []
    for col, val in enumerate([100, 200, 300]):
        m = 30
        xs.append(col + rng.uniform(0, 1, m))
        ys.append(rng.uniform(0, 1, m))
        zs.append(rng.uniform(0, 0.1, m))
        it.append(np.full(m, val))
    r = rasterize_points(*(np.concatenate(a) for a in (xs, ys, zs, it)), grid, intensity_lohi=(100.0, 300.0))
    np.testing.assert_allclose(r["inv_intensity"][0], [1.0, 0.5, 0.0], atol=1e-6)
    r = rasterize_points(*(np.concatenate(a) for a in (xs, ys, zs, it)), grid)  # robust percentiles
    inv = r["inv_intensity"][0]
    assert inv[0] > inv[1] > inv[2] and inv.min() >= 0 and inv.max() <= 1


def test_point_density_and_g_res_rule():
    # a jittered lattice at 4 pts/m2: 15 points need 3.75 m2 -> 1.936 m -> 7 imagery pixels of 0.3 m = 2.1 m
    rng = np.random.default_rng(5)
    g = np.arange(0, 200, 0.5) + 0.25
    X, Y = np.meshgrid(g, g)
    x = 500_000 + X.ravel() + rng.uniform(-0.2, 0.2, X.size)
    y = 4_000_000 + Y.ravel() + rng.uniform(-0.2, 0.2, X.size)
    d = point_density(x, y)
    assert d == pytest.approx(4.0, rel=0.02)
    res = choose_g_res(d, 15, 0.3)
    assert res == pytest.approx(2.1)
    assert choose_g_res(4.0, 15, None) == pytest.approx(1.95)  # no imagery: 5 cm steps
    assert choose_g_res(4.0, 30, 0.3) == pytest.approx(3.0)
    # cells at that size do hold >= 15 points
    grid = SceneGrid.from_bounds(UTM10, 500_000, 4_000_000, 500_200, 4_000_200, res)
    r = rasterize_points(x, y, np.zeros(x.size), np.ones(x.size), grid)
    inner = r["count"][1:-1, 1:-1]
    assert np.median(inner) >= 15 and inner.min() >= 12


def test_density_ignores_holes():
    # half of the footprint is a lake with no returns: density is of the covered part
    x, y, _ = plane_points(40_000, 100.0, 0.0)
    keep = x - x.min() < 50.0
    assert point_density(x[keep], y[keep]) == pytest.approx(point_density(x, y), rel=0.1)


def test_read_laz_in_utm(tmp_path):
    x, y, z = plane_points(5000, 50.0, 10.0, x0=494_000.0, y0=4_877_000.0)
    cls = np.full(len(x), 2)
    cls[:10] = 7  # low noise, dropped
    p = write_las(tmp_path / "a.laz", x, y, z, classification=cls)
    pts = read_lidar(p)
    assert pts.crs.to_epsg() == 26910
    assert pts.n_points == len(x) - 10 and pts.n_read == len(x)
    np.testing.assert_allclose(pts.x, x[10:], atol=2e-3)
    np.testing.assert_allclose(pts.z, z[10:], atol=2e-3)


@pytest.mark.parametrize("epsg,unit,lon,lat", [(2992, 0.3048, -123.07, 44.05), (2286, 1200 / 3937, -122.6, 45.7)])
def test_feet_state_plane_to_utm_metres(tmp_path, epsg, unit, lon, lat):
    # EPSG:2992 Oregon Lambert (international ft) at Eugene; EPSG:2286 Washington South (US survey ft)
    # at Vancouver WA: both in UTM 10N
    to_ft = Transformer.from_crs(4326, epsg, always_xy=True)
    cx, cy = to_ft.transform(lon, lat)
    rng = np.random.default_rng(6)
    n = 3000
    x = cx + rng.uniform(0, 1500, n)
    y = cy + rng.uniform(0, 1500, n)
    z_ft = 400.0 + rng.uniform(0, 50, n)
    p = write_las(tmp_path / "ft.las", x, y, z_ft, crs=epsg, version="1.2", point_format=3)
    pts = read_lidar(p)
    assert pts.crs.to_epsg() == 26910
    ex, ey = Transformer.from_crs(epsg, 26910, always_xy=True).transform(np.round(x, 3), np.round(y, 3))
    assert np.abs(pts.x - ex).max() < 5e-3 and np.abs(pts.y - ey).max() < 5e-3
    np.testing.assert_allclose(pts.z, np.round(z_ft, 3) * unit, atol=1e-6)
    # distances come out in metres: feet times the unit, up to the two projections' scale factors
    d_ft = np.hypot(x[1:] - x[0], y[1:] - y[0])
    d_m = np.hypot(pts.x[1:] - pts.x[0], pts.y[1:] - pts.y[0])
    np.testing.assert_allclose(d_m, d_ft * unit, rtol=2e-3)


def test_lidar_crs_override(tmp_path):
    x, y, z = plane_points(500, 20.0, 0.0, x0=494_000.0, y0=4_877_000.0)
    p = write_las(tmp_path / "nocrs.laz", x, y, z, crs=None)
    with pytest.raises(InputError, match=r"nocrs\.laz: no CRS.*--lidar-crs"):
        read_lidar(p)
    pts = read_lidar(p, lidar_crs="EPSG:26910")
    assert pts.crs.to_epsg() == 26910 and pts.n_points == 500
    with pytest.raises(InputError, match="cannot parse CRS"):
        read_lidar(p, lidar_crs="EPSG:99999999")


def test_bad_lidar_files(tmp_path):
    x, y, z = plane_points(20_000, 50.0, 5.0, x0=494_000.0, y0=4_877_000.0)
    good = write_las(tmp_path / "good.laz", x, y, z).read_bytes()
    cases = {
        "empty.laz": b"",
        "garbage.las": b"this is not a point cloud" * 10,
        "truncated.laz": good[: len(good) // 2],
        "header_only.laz": good[:400],
    }
    for name, data in cases.items():
        p = tmp_path / name
        p.write_bytes(data)
        with pytest.raises(InputError) as ei:
            read_lidar(p)
        msg = str(ei.value)
        assert msg.startswith(str(p)) and "\n" not in msg, msg
    with pytest.raises(InputError, match="file not found"):
        read_lidar(tmp_path / "missing.laz")


def test_untransformable_crs(tmp_path):
    x, y, z = plane_points(200, 20.0, 0.0)
    local = ('LOCAL_CS["site grid",LOCAL_DATUM["site",0],UNIT["metre",1],'
             'AXIS["Easting",EAST],AXIS["Northing",NORTH]]')
    p = write_las(tmp_path / "local.laz", x, y, z, crs=None)
    with pytest.raises(InputError, match=r"local\.laz: .*(projected nor geographic|cannot)"):
        read_lidar(p, lidar_crs=local)


@pytest.mark.parametrize("crs,coord", [(2992, 1e9), (32610, 5e7), ("+proj=ortho +lat_0=0 +lon_0=0 +units=m", 1e7)])
def test_coordinates_the_crs_cannot_place(tmp_path, crs, coord):
    # a wrong CRS for the coordinates: off the projection, or far outside the CRS's area of use
    p = write_las(tmp_path / "far.las", np.array([coord, coord + 1, coord + 2]), np.array([coord, coord, coord + 1.0]),
                  np.array([1.0, 2.0, 3.0]), crs=crs)
    with pytest.raises(InputError, match=r"far\.las: .*(cannot be transformed|far outside the area)"):
        read_lidar(p)


def test_reprojection_beyond_stale_header_bounds(tmp_path):
    # a writer that left the header bounds too small: points past them are still reprojected exactly
    from lightning_trav.data.raw.lidar import PointReprojector

    to_ft = Transformer.from_crs(4326, 2992, always_xy=True)
    cx, cy = to_ft.transform(-123.07, 44.05)
    rep = PointReprojector(PCRS.from_epsg(2992), CRS.from_epsg(26910), (cx, cy, cx + 1000, cy + 1000), 0.3048,
                           tmp_path / "x.las")
    x = cx + np.array([0.0, 500.0, 1000.0, 5000.0, -3000.0])
    y = cy + np.array([0.0, 500.0, 1000.0, 8000.0, -2000.0])
    ox, oy = rep(x, y)
    ex, ey = Transformer.from_crs(2992, 26910, always_xy=True).transform(x, y)
    assert np.abs(ox - ex).max() < 1e-3 and np.abs(oy - ey).max() < 1e-3
