"""Checkpoint -> `lightning-trav export` -> `lightning-trav onboard` on a held-out scene and on Autzen."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from lightning_trav_deploy.onboard import cli as onboard

from lightning_trav.data.scene import load_scene
from lightning_trav.geo.crs import to_wgs84
from lightning_trav.runtime.constraints import Constraints, constrained_cost


def _latlon(grid, row: int, col: int) -> str:
    x, y = grid.cell_to_world(row, col)
    lon, lat = to_wgs84(grid.crs, np.array([x]), np.array([y]))
    return f"{float(lat[0])!r},{float(lon[0])!r}"


def test_exported_model_plans_on_held_out_scene(small_ckpt, small_onnx, prepared_scenes, tmp_path) -> None:
    import torch

    from lightning_trav.data.channels import build_lidar_stack
    from lightning_trav.inference import tiled_predict
    from lightning_trav.models.network import network_from_checkpoint
    from lightning_trav.planning import astar
    from lightning_trav.planning.metrics import path_length, path_mean_cost
    from lightning_trav.runtime.costmap_io import read_costmap

    sc = prepared_scenes / "s03"  # never seen by the (trained-like) checkpoint; G_res 1 m as exported
    scene = load_scene(sc)
    g = scene.grid
    out = tmp_path / "out"
    assert onboard(["--model", str(small_onnx), "--scene", str(sc), "--goal", _latlon(g, 4, 60),
                    "--start", _latlon(g, 60, 3), "--out", str(out), "--k", "4", "--tile", "32", "--overlap", "8"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["start_cell"] == [60, 3] and summary["goal_cell"] == [4, 60]
    assert summary["config_hash"] and 1 <= len(summary["routes"]) <= 4
    # The written costmap is 1 - T of the checkpoint's network on this scene's imagery and LiDAR
    # (same tiling, torch instead of onnxruntime) under the model's hard constraints: channel
    # order, imagery scaling and orientation, and the LiDAR stack all reach the robot as in training.
    net, _ = network_from_checkpoint(small_ckpt)

    def torch_run(image, lidar):
        with torch.no_grad():
            return net(torch.from_numpy(image), torch.from_numpy(lidar))["traversability"].numpy()

    t = tiled_predict(torch_run, scene.rgb, build_lidar_stack(scene.rasters, scene.meta.height_offset), 2, tile=32,
                      overlap=8, multiple=net.size_multiple)
    cost, _ = read_costmap(out / "costmap.tif")
    assert summary["constraints"] == Constraints().to_dict()  # the checkpoint records none: the defaults
    want = constrained_cost(np.clip(1.0 - t.astype(np.float64), 0.0, 1.0), scene.rasters)
    assert (want == 1.0).any()  # the scene's OSM water
    assert np.ptp(t) > 0.3 and np.abs(cost - want).max() < 1e-4
    # The chosen route is the cheapest route on that costmap (A* on it, independently)
    best = astar(want, (60, 3), (4, 60))
    r0 = summary["routes"][0]
    assert r0["length_m"] == pytest.approx(path_length(best.cells, 1.0), abs=1e-3)
    assert r0["mean_cost"] == pytest.approx(path_mean_cost(want, best.cells), abs=1e-4)
    assert (out / "routes.png").stat().st_size > 10_000
    # the fp16 variant plans too, on nearly the same costmap
    fp16 = ["--model", str(small_onnx.with_name("model.fp16.onnx")), "--scene", str(sc), "--goal", _latlon(g, 4, 60)]
    assert onboard([*fp16, "--out", str(tmp_path / "fp16"), "--no-png", "--tile", "32", "--overlap", "8"]) == 0
    half, _ = read_costmap(tmp_path / "fp16" / "costmap.tif")
    assert np.abs(half - cost).max() < 0.02 * np.ptp(t)


@pytest.mark.real
def test_onboard_plans_on_prepared_autzen(real_data: Path, small_onnx, tmp_path) -> None:
    from lightning_trav.data.prepare.cli import cli as prepare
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
    argv = ["--model", str(small_onnx), "--scene", str(scenes / "autzen"), "--goal", goal, "--out", str(out)]
    argv += ["--k", "2"]
    assert onboard(argv) == 2 and not out.exists()  # exported at G_res 1 m; Autzen's cells are coarser
    assert onboard(argv + ["--allow-res-mismatch"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["utm_epsg"] == 26910 and summary["goal_cell"] == [int(rows[far]), int(cols[far])]
    assert summary["routes"][0]["length_m"] > 20
    gj = json.loads((out / "route.geojson").read_text())
    lon, lat = gj["features"][0]["geometry"]["coordinates"][0]
    assert -123.1 < lon < -123.0 and 44.0 < lat < 44.1  # Eugene, Oregon
