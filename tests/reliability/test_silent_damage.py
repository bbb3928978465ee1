"""Case 8: float imagery with NaN pixels, imagery with nodata, an OSM file for another area.

The costmap CRS case is in test_replan_input.py.
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from affine import Affine

from lightning_trav.data.prepare.cli import cli
from lightning_trav.data.scene import load_scene
from tests.helpers.raw_data import UTM10, scene_origin, write_raw_scene, write_tif
from tests.reliability.cli_process import prepare_args

pytestmark = pytest.mark.timeout(120)


def test_float_imagery_with_nan_pixels_keeps_its_colours(tmp_path, capsys):
    rng = np.random.default_rng(0)
    img = rng.uniform(100.0, 3000.0, (3, 200, 200)).astype(np.float32)  # 16-bit-like reflectances as float
    holes = rng.random((200, 200)) < 0.0004
    img[:, holes] = np.nan
    raw, out = tmp_path / "raw", tmp_path / "scenes"
    write_raw_scene(raw, "a", 0, imagery=img)
    assert cli(prepare_args(raw, out)) == 0
    sc = load_scene(out / "a")
    rgb = sc.rgb.astype(np.float64)
    assert 0.9 < sc.meta.extra["imagery_cover"] < 1.0  # the cells a NaN pixel blanks are not covered
    # before: every pixel 0 (one NaN poisoned the stretch); now the stretch spans the range
    assert rgb.mean() > 60 and rgb.std() > 30
    # a NaN pixel blanks only the output pixels it touches (bilinear: its neighbours)
    assert (rgb.sum(axis=0) == 0).mean() < 0.01


def _imagery_without_data(kind: str, cols: int) -> tuple[np.ndarray, dict]:
    """The scene's 0.5 m imagery (200 px over the 80 m scene + 10 m each side), its ``cols`` west columns no data."""
    rng = np.random.default_rng(1)
    if kind == "float-nan":
        img = rng.uniform(100.0, 3000.0, (3, 200, 200)).astype(np.float32)
        img[:, :, :cols] = np.nan
        return img, {}
    img = rng.integers(1, 255, (3, 200, 200), dtype=np.uint8)
    img[:, :, :cols] = 0
    return img, {"nodata": 0}


@pytest.mark.parametrize("kind", ["float-nan", "uint8-nodata"])
def test_imagery_pixels_without_data_are_invalid_cells(tmp_path, capsys, kind):
    # before: NaN / nodata pixels came out black in valid cells and the cover was 100 %
    raw, out = tmp_path / "raw", tmp_path / "scenes"
    write_raw_scene(raw, "a", 0, osm=False, traces=False)
    img, kw = _imagery_without_data(kind, 60)  # west 30 m: 20 m of the 80 m scene
    x0, y0 = scene_origin(0)
    write_tif(raw / "geotiff" / "a.tif", img, UTM10, Affine(0.5, 0, x0 - 10, 0, -0.5, y0 + 90), **kw)
    assert cli(prepare_args(raw, out, "--require", "lidar,imagery")) == 0
    sc = load_scene(out / "a")
    f = sc.meta.img_factor
    valid = sc.rasters["valid"].astype(bool)
    black = (sc.rgb.sum(axis=0) == 0).reshape(valid.shape[0], f, valid.shape[1], f).any(axis=(1, 3))
    assert not (valid & black).any(), "a valid cell holds imagery pixels without data"
    assert 0.7 < sc.meta.extra["imagery_cover"] < 0.8  # the scene's east 60 m of 80
    # mostly no data: the usual cover error, nothing written
    img, kw = _imagery_without_data(kind, 150)
    write_tif(raw / "geotiff" / "a.tif", img, UTM10, Affine(0.5, 0, x0 - 10, 0, -0.5, y0 + 90), **kw)
    shutil.rmtree(out)
    capsys.readouterr()
    assert cli(prepare_args(raw, out, "--require", "lidar,imagery")) == 2
    err = [x for x in capsys.readouterr().err.splitlines() if x.startswith("error:")]
    assert len(err) == 1 and err[0].startswith(f"error: {raw / 'geotiff' / 'a.tif'}: imagery does not cover "
                                               f"the LiDAR extent of a.laz"), err
    assert "NaN and nodata pixels count as uncovered" in err[0]
    assert not (out / "a").exists()


def test_osm_file_for_another_area_is_warned_about(tmp_path, capsys):
    raw, out = tmp_path / "raw", tmp_path / "scenes"
    write_raw_scene(raw, "a", 0)
    write_raw_scene(tmp_path / "far", "a", 60, traces=False)  # the same name, 60 km away
    shutil.copy(tmp_path / "far" / "OSM" / "a.gpkg", raw / "OSM" / "a.gpkg")
    assert cli(prepare_args(raw, out)) == 0
    err = capsys.readouterr().err
    assert (f"warning: {raw / 'OSM' / 'a.gpkg'}: no road, track, path or water within the scene a (an OSM file "
            f"for another area?); its OSM masks are empty") in err
    assert load_scene(out / "a").rasters["osm_track"].sum() == 0


def test_osm_file_for_the_scene_is_not_warned_about(tmp_path, capsys):
    raw, out = tmp_path / "raw", tmp_path / "scenes"
    write_raw_scene(raw, "a", 0)
    assert cli(prepare_args(raw, out)) == 0
    assert "OSM masks are empty" not in capsys.readouterr().err
