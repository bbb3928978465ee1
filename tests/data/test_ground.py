"""The ground model (data/ground/): a known plane under a canopy, water evidence, old scenes, prepare, synth truth."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from rasterio.crs import CRS

from lightning_trav.data.channels import GROUND_MASK, GROUND_RASTERS
from lightning_trav.data.ground.model import ground_model
from lightning_trav.data.raw.lidar import LidarPoints
from lightning_trav.data.scene import META_FILE, OPTIONAL_RASTERS, list_scenes, load_scene
from lightning_trav.geo.grid import SceneGrid

UTM10 = CRS.from_epsg(26910)
X0, Y0 = 500_000.0, 4_000_000.0
SIZE = 60.0
RES = 1.0
SLOPE_X, SLOPE_Y = 0.08, -0.05  # the ground plane: z = 100 + 0.08 x - 0.05 y (a 5.4 deg tilt)
CROWN = (16.0, 28.0, 24.0, 36.0)  # x0, x1, y0, y1 of a closed crown: no pulse reaches the ground


def plane(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return 100.0 + SLOPE_X * (x - X0) + SLOPE_Y * (y - Y0)


def _grid() -> SceneGrid:
    return SceneGrid(UTM10, X0, Y0 + SIZE, RES, int(SIZE / RES), int(SIZE / RES))


def canopy_cloud(seed: int = 0, classified: bool = True) -> LidarPoints:
    """8 pulses/m^2 over a tilted plane; a forest stand (x < 30 m) of 8-15 m crowns, one of them closed.

    Open ground: one ground return per pulse. In the stand a pulse's first return is the crown
    and 40 % of pulses also reach the ground; under the closed crown none do.
    """
    rng = np.random.default_rng(seed)
    n = int(8 * SIZE * SIZE)
    px = X0 + rng.uniform(0, SIZE, n)
    py = Y0 + rng.uniform(0, SIZE, n)
    lx, ly = px - X0, py - Y0
    stand = lx < 30.0
    closed = (lx >= CROWN[0]) & (lx < CROWN[1]) & (ly >= CROWN[2]) & (ly < CROWN[3])
    top = plane(px, py) + rng.uniform(8.0, 15.0, n)
    reach = ~stand | ((rng.random(n) < 0.4) & ~closed)
    g = plane(px, py) + rng.normal(0, 0.03, n)
    # canopy first returns, then the ground (last) returns
    x = np.concatenate([px[stand], px[reach]])
    y = np.concatenate([py[stand], py[reach]])
    z = np.concatenate([top[stand], g[reach]])
    first = np.concatenate([np.ones(stand.sum(), bool), ~stand[reach]])
    cls = np.concatenate([np.full(stand.sum(), 5, np.uint8), np.full(reach.sum(), 2, np.uint8)])
    if not classified:
        cls[:] = 1
    return LidarPoints(x, y, z, np.full(x.size, 1000, np.uint16), UTM10, Path("mem.laz"), "", x.size,
                       classification=cls, first_return=first)


def _truth_plane(grid: SceneGrid) -> np.ndarray:
    rows, cols = np.mgrid[0:grid.height, 0:grid.width]
    return plane(*grid.cell_to_world(rows, cols))


@pytest.mark.parametrize("classified", [True, False])
def test_ground_plane_under_a_canopy(classified):
    # Whether from the classes or from the filter, the dtm is the plane (not the 8-15 m canopy):
    # within 0.05 m RMS where the cell has ground returns (noise 0.03 m / sqrt(~3-8 returns) plus
    # the plane's tilt across the cell) and 0.3 m under the closed crown, interpolated from its
    # rim (nearest neighbour and 32 Laplace sweeps over a 12 x 12 m hole in a 5.4 deg plane).
    grid = _grid()
    gm = ground_model(canopy_cloud(classified=classified), grid)
    r, info = gm.rasters, gm.info
    assert info["source"] == ("classes" if classified else "filter")
    assert (info["classes"] == [2, 8]) if classified else (info["filter"] == "smrf" and "params" in info)
    truth = _truth_plane(grid)
    err = r["dtm"].astype(np.float64) - truth
    filled = r["dtm_filled"].astype(bool)
    rows, cols = np.mgrid[0:grid.height, 0:grid.width]
    under = ((cols >= CROWN[0] + 1) & (cols < CROWN[1] - 1)  # one cell inside the crown's edge
             & (rows >= SIZE - CROWN[3] + 1) & (rows < SIZE - CROWN[2] - 1))
    assert filled[under].all() and filled.mean() < 0.08
    assert np.sqrt(np.mean(err[~filled] ** 2)) < 0.05
    assert np.abs(err[filled]).max() < 0.3
    # vegetation: canopy 8-15 m over the stand, none in the open; cover 1 under the closed crown
    stand = cols < 29
    open_ = cols > 31
    assert 8.0 < np.median(r["chm"][stand]) < 15.5 and r["chm"][open_].max() < 0.3
    assert r["canopy_cover"][under].min() == 1.0 and r["canopy_cover"][open_].max() == 0.0
    # the plane's own slope (atan(hypot(0.08, 0.05)) = 0.094 rad) and step (to the diagonal
    # neighbour: 0.08 + 0.05 = 0.13 m), no roughness
    assert np.median(r["ground_slope"][open_]) == pytest.approx(math.atan(math.hypot(SLOPE_X, SLOPE_Y)), abs=0.01)
    assert np.median(r["ground_step"][open_]) == pytest.approx(abs(SLOPE_X) + abs(SLOPE_Y), abs=0.03)
    assert np.percentile(r["ground_step"][open_], 95) < 0.2
    assert np.percentile(r["ground_roughness"][open_], 95) < 0.03
    assert info["filled_share"] == pytest.approx(filled.mean(), abs=1e-4)


def flat_cloud_with_void(hill: bool, seed: int = 1) -> LidarPoints:
    """8 pulses/m^2 of ground; no return in a 16 x 16 m square in the middle, on flat ground or a hilltop."""
    rng = np.random.default_rng(seed)
    n = int(8 * SIZE * SIZE)
    lx, ly = rng.uniform(0, SIZE, n), rng.uniform(0, SIZE, n)
    void = (np.abs(lx - 30) < 8) & (np.abs(ly - 30) < 8)
    lx, ly = lx[~void], ly[~void]
    z = 100.0 + rng.normal(0, 0.03, lx.size)
    if hill:
        z += 6.0 * np.exp(-((lx - 30) ** 2 + (ly - 30) ** 2) / (2 * 12.0**2))
    return LidarPoints(X0 + lx, Y0 + ly, z, np.full(lx.size, 1000, np.uint16), UTM10, Path("mem.laz"), "",
                       lx.size, classification=np.full(lx.size, 2, np.uint8), first_return=np.ones(lx.size, bool))


def test_water_evidence_on_a_void():
    # A void in low flat ground reads as water; the same void on a hilltop does not; open ground is 0.
    grid = _grid()
    rows, cols = np.mgrid[0:grid.height, 0:grid.width]
    inner = (np.abs(cols + 0.5 - 30) < 6) & (np.abs(rows + 0.5 - 30) < 6)
    far = (np.abs(cols + 0.5 - 30) > 12) | (np.abs(rows + 0.5 - 30) > 12)
    flat = ground_model(flat_cloud_with_void(hill=False), grid).rasters
    hill = ground_model(flat_cloud_with_void(hill=True), grid).rasters
    assert flat["water_evidence"][inner].min() == 1.0
    assert np.percentile(flat["water_evidence"][far], 99) < 0.5
    assert hill["water_evidence"][inner].max() == 0.0
    assert flat["dtm_filled"][inner].all() and np.isfinite(flat["dtm"][inner]).all()
    # class 9 returns are water evidence by themselves, whatever the density
    pts = flat_cloud_with_void(hill=True)
    wet = (pts.x - X0 < 10) & (pts.y - Y0 < 10)
    pts.classification[wet] = 9
    w = ground_model(pts, grid).rasters["water_evidence"]
    assert w[(cols < 9) & (rows > SIZE - 9)].min() == 1.0


def test_cells_beyond_the_survey_are_nan():
    # A survey covering the lower-left triangle of its grid: the other corner has no LiDAR.
    pts = flat_cloud_with_void(hill=False)
    keep = (pts.x - X0) + (pts.y - Y0) < SIZE
    tri = LidarPoints(pts.x[keep], pts.y[keep], pts.z[keep], pts.intensity[keep], UTM10, Path("m.laz"), "",
                      int(keep.sum()), classification=pts.classification[keep], first_return=pts.first_return[keep])
    grid = _grid()
    r = ground_model(tri, grid).rasters
    rows, cols = np.mgrid[0:grid.height, 0:grid.width]
    beyond = (cols + 0.5) + (SIZE - rows - 0.5) > SIZE + 2
    for name in GROUND_RASTERS:
        assert np.isnan(r[name][beyond]).all(), name
    assert not r[GROUND_MASK][beyond].any()
    assert np.isfinite(r["dtm"][(cols + 0.5) + (SIZE - rows - 0.5) < SIZE - 2]).all()


def _synth_prepared(tmp_path: Path, unclassified: bool, name: str) -> Path:
    from lightning_trav.data.prepare.cli import cli
    from lightning_trav.synth.config import SynthConfig
    from lightning_trav.synth.world import generate_world

    raw = tmp_path / f"raw_{unclassified}"
    if not raw.exists():
        generate_world(SynthConfig(n_scenes=1, seed=5, size_m=90.0, density=6.0, unclassified=unclassified), raw,
                       workers=1, progress=False)
    out = tmp_path / name
    assert cli(["--raw", str(raw), "--out", str(out), "--no-progress", "--require", "lidar"]) == 0
    return list_scenes(out)[0]


@pytest.mark.parametrize("unclassified", [False, True])
def test_prepare_synth_writes_the_ground_model_near_the_truth(tmp_path, unclassified):
    from lightning_trav.geo.raster_io import read_geotiff

    a = _synth_prepared(tmp_path, unclassified, "a")
    sc = load_scene(a, with_rgb=False)
    assert sc.has_ground and sc.missing_rasters == ()
    for name in GROUND_RASTERS:
        assert sc.rasters[name].dtype == np.float32 and sc.rasters[name].shape == sc.grid.shape
    assert sc.rasters[GROUND_MASK].dtype == np.uint8
    g = sc.meta.ground
    assert g["source"] == ("filter" if unclassified else "classes")
    assert {"interpolation", "filled_share", "ground_share", "footprint_m"} <= set(g)
    assert 0.3 < g["ground_share"] < 0.9 and 0.0 <= g["filled_share"] < 0.1
    assert g["footprint_m"] == 2.0
    # against the true terrain (truth/<id>_dem.tif): dtm within 0.25 m RMS where the ground is
    # gentle, while the mean height of all returns (height.tif) is metres off under the trees
    raw = tmp_path / f"raw_{unclassified}"
    dem, tg = read_geotiff(raw / "truth" / f"{sc.scene_id}_dem.tif")
    cover, _ = read_geotiff(raw / "truth" / f"{sc.scene_id}_landcover.tif")
    assert tg.crs == sc.grid.crs and tg.res == 1.0
    rows, cols = np.mgrid[0:sc.grid.height, 0:sc.grid.width]
    tr, tc = tg.world_to_cell(*sc.grid.cell_to_world(rows, cols))
    truth, lc = dem[tr, tc].astype(np.float64), cover[tr, tc]
    from scipy import ndimage

    gentle = ndimage.maximum_filter(truth, 3) - ndimage.minimum_filter(truth, 3) < 1.0
    rmse = float(np.sqrt(np.nanmean((sc.rasters["dtm"][gentle] - truth[gentle]) ** 2)))
    assert rmse < 0.25
    trees = gentle & (lc == 1)
    if trees.sum() > 20:
        assert float(np.nanmean(sc.rasters["height"][trees] - truth[trees])) > 2.0


def test_prepared_ground_is_deterministic(tmp_path):
    a = _synth_prepared(tmp_path, True, "a")
    b = _synth_prepared(tmp_path, True, "b")
    ma, mb = json.loads((a / META_FILE).read_text()), json.loads((b / META_FILE).read_text())
    assert ma["ground"] == mb["ground"]
    ra, rb = load_scene(a, with_rgb=False).rasters, load_scene(b, with_rgb=False).rasters
    for name in OPTIONAL_RASTERS:
        np.testing.assert_array_equal(ra[name], rb[name], err_msg=name)


def test_old_scene_without_ground_loads(tmp_path):
    # A scene prepared before the ground model: no ground files, no "ground" in meta.json.
    from lightning_trav.data.scene import scene_complete

    a = _synth_prepared(tmp_path, False, "a")
    full = load_scene(a, with_rgb=False)
    for name in OPTIONAL_RASTERS:
        (a / f"{name}.tif").unlink()
    assert not scene_complete(a)  # a scene prepared with the ground model lost its files: rebuild it
    meta = json.loads((a / META_FILE).read_text())
    del meta["ground"]
    (a / META_FILE).write_text(json.dumps(meta))
    assert scene_complete(a)
    old = load_scene(a, with_rgb=False)
    assert old.meta.ground == {} and not old.has_ground
    assert old.missing_rasters == OPTIONAL_RASTERS
    assert set(full.rasters) - set(old.rasters) == set(OPTIONAL_RASTERS)
    for name in old.rasters:
        np.testing.assert_array_equal(old.rasters[name], full.rasters[name])


def test_ground_footprint_flag(tmp_path, capsys):
    # --ground-footprint sets the slope's baseline (recorded, and part of the fingerprint); 0 is refused.
    from lightning_trav.data.ground.model import footprint_step
    from lightning_trav.data.prepare.cli import cli
    from tests.helpers.raw_data import write_raw_scene

    raw = tmp_path / "raw"
    write_raw_scene(raw, "s", 0, 60.0, osm=False, traces=False)
    base = ["--raw", str(raw), "--out", str(tmp_path / "out"), "--require", "lidar", "--no-progress"]
    assert cli([*base, "--ground-footprint", "0"]) == 2
    assert "error: --ground-footprint" in capsys.readouterr().err
    assert cli([*base, "--ground-footprint", "9"]) == 0
    sc = load_scene(tmp_path / "out" / "s", with_rgb=False)
    g = sc.meta.ground
    assert g["footprint_m"] == 9.0 and g["slope_step_cells"] == footprint_step(9.0, sc.meta.g_res) > 1
    assert sc.meta.extra["fingerprint"]["options"]["ground_footprint_m"] == 9.0
    # the ramp rises 0.1 m per m eastwards: a 9 m baseline measures it as well (away from the edge)
    inner = sc.rasters["ground_slope"][5:-5, 5:-5]
    assert np.median(inner) == pytest.approx(math.atan(0.1), abs=0.01)


def test_fill_holes_keeps_known_cells_and_bridges_a_plane():
    from lightning_trav.data.ground.surface import fill_holes

    rows, cols = np.mgrid[0:40, 0:40]
    plane_z = 0.3 * cols - 0.2 * rows
    known = np.ones((40, 40), bool)
    known[18:22, 10:14] = False  # a 4 x 4 hole: nearest neighbour alone is off by up to ~0.5 m
    out = fill_holes(np.where(known, plane_z, np.nan), known)
    np.testing.assert_array_equal(out[known], plane_z[known])
    assert np.abs(out - plane_z).max() < 0.05
