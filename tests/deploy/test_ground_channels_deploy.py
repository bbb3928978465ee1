"""A model with ground channels on the robot: onboard and the ROS node refuse a scene without them, one line."""

from __future__ import annotations

import json

import pytest
from lightning_trav_deploy.onboard import cli

from lightning_trav import InputError
from lightning_trav.data.channels import GROUND_RASTERS, LIDAR_CHANNELS
from lightning_trav.data.scene import read_meta
from tests.deploy.onnx_models import make_tiny_onnx
from tests.helpers.scenes import make_prepared_scenes

GROUND_NET = [*LIDAR_CHANNELS, *GROUND_RASTERS]


def _goal(scene) -> str:
    x, y = read_meta(scene).scene_grid.cell_to_world(5, 58)
    return f"{float(x)!r},{float(y)!r}"


def test_onboard_refuses_a_scene_lacking_a_channel_the_model_needs(prepared_scenes, tmp_path, capsys) -> None:
    model = make_tiny_onnx(tmp_path / "ground.onnx", lidar_channels=GROUND_NET)
    sc = prepared_scenes / "s00"  # prepared before the ground model: no dtm.tif
    out = tmp_path / "out"
    rc = cli(["--model", str(model), "--scene", str(sc), "--goal-utm", _goal(sc), "--out", str(out), "--no-png"])
    assert rc == 2 and not out.exists()
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err == (f"error: {sc}: no dtm.tif, which the model's LiDAR channel 'dtm' needs "
                   "(prepared before the ground model: rerun `prepare`)")


def test_onboard_runs_a_ground_model_on_a_ground_scene(tmp_path) -> None:
    model = make_tiny_onnx(tmp_path / "ground.onnx", lidar_channels=GROUND_NET)
    sc = make_prepared_scenes(tmp_path / "scenes", n_scenes=1, ground=True)[0]
    out = tmp_path / "out"
    assert cli(["--model", str(model), "--scene", str(sc), "--goal-utm", _goal(sc), "--out", str(out),
                "--no-png", "--k", "1"]) == 0
    assert json.loads((out / "summary.json").read_text())["routes"]


def test_ros_node_refuses_the_scene_before_starting(prepared_scenes, tmp_path) -> None:
    pytest.importorskip("rclpy")
    from lightning_trav_deploy.ros2 import build_parser, load_costmap

    model = make_tiny_onnx(tmp_path / "ground.onnx", lidar_channels=GROUND_NET)
    args = build_parser().parse_args(["--model", str(model), "--scene", str(prepared_scenes / "s01")])
    with pytest.raises(InputError, match=r"s01: no dtm.tif, which the model's LiDAR channel 'dtm' needs"):
        load_costmap(args)
