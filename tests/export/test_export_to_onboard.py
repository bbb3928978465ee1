"""Checkpoint -> `python -m export` -> `python -m deploy.onboard` on a held-out scene and on Autzen."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from deploy.onboard import cli as onboard
from lightning_trav.data.scene import load_scene
from lightning_trav.geo.crs import to_wgs84


def _latlon(grid, row: int, col: int) -> str:
    x, y = grid.cell_to_world(row, col)
    lon, lat = to_wgs84(grid.crs, np.array([x]), np.array([y]))
    return f"{float(lat[0])!r},{float(lon[0])!r}"


def test_exported_model_plans_on_held_out_scene(small_onnx, prepared_scenes, tmp_path) -> None:
    sc = prepared_scenes / "s03"  # never seen by the (untrained) checkpoint; G_res 1 m as exported
    g = load_scene(sc, with_rgb=False).grid
    out = tmp_path / "out"
    assert onboard(["--model", str(small_onnx), "--scene", str(sc), "--goal", _latlon(g, 4, 60),
                    "--start", _latlon(g, 60, 3), "--out", str(out), "--k", "4", "--tile", "32"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["start_cell"] == [60, 3] and summary["goal_cell"] == [4, 60]
    assert summary["config_hash"] and 1 <= len(summary["routes"]) <= 4
    lengths = [r["length_m"] for r in summary["routes"]]
    assert lengths[0] >= np.hypot(56, 57) - 1e-6  # no shorter than the straight line
    assert (out / "routes.png").stat().st_size > 10_000
    # the fp16 variant plans too
    assert onboard(["--model", str(small_onnx.with_name("model.fp16.onnx")), "--scene", str(sc), "--goal",
                    _latlon(g, 4, 60), "--out", str(tmp_path / "fp16"), "--no-png"]) == 0


@pytest.mark.real
def test_onboard_plans_on_prepared_autzen(real_data: Path, small_onnx, tmp_path) -> None:
    from lightning_trav.data.prepare import cli as prepare
    from tests.helpers.scenes import autzen_raw_layout

    raw = autzen_raw_layout(real_data, tmp_path / "raw")
    scenes = tmp_path / "scenes"
    if prepare(["--raw", str(raw), "--out", str(scenes), "--require", "lidar,imagery", "--no-progress"]) != 0:
        pytest.fail("prepare failed on Autzen")
    sc = load_scene(scenes / "autzen", with_rgb=False)
    g = sc.grid
    valid = sc.rasters["valid"].astype(bool)
    rows, cols = np.nonzero(valid)
    far = np.argmax(rows - cols)  # a valid cell towards the bottom-left corner
    goal = _latlon(g, int(rows[far]), int(cols[far]))
    out = tmp_path / "out"
    argv = ["--model", str(small_onnx), "--scene", str(scenes / "autzen"), "--goal", goal, "--out", str(out), "--k", "2"]
    assert onboard(argv) == 2 and not out.exists()  # exported at G_res 1 m; Autzen's cells are coarser
    assert onboard(argv + ["--allow-res-mismatch"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["utm_epsg"] == 26910 and summary["goal_cell"] == [int(rows[far]), int(cols[far])]
    assert summary["routes"][0]["length_m"] > 20
    gj = json.loads((out / "route.geojson").read_text())
    lon, lat = gj["features"][0]["geometry"]["coordinates"][0]
    assert -123.1 < lon < -123.0 and 44.0 < lat < 44.1  # Eugene, Oregon
