"""Case 8: float imagery with NaN pixels, an OSM file for another area.

The costmap CRS case is in test_replan_input.py.
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from lightning_trav.data.prepare_cli import cli
from lightning_trav.data.scene import load_scene
from tests.helpers.raw_data import write_raw_scene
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
    assert sc.meta.extra["imagery_cover"] == 1.0
    # before: every pixel 0 (one NaN poisoned the stretch); now the stretch spans the range
    assert rgb.mean() > 60 and rgb.std() > 30
    # a NaN pixel blanks only the output pixels it touches (bilinear: its neighbours)
    assert (rgb.sum(axis=0) == 0).mean() < 0.01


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
