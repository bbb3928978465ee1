"""The hard constraints are one definition: the benchmark and the robot build the same cost array."""

from __future__ import annotations

import json

import numpy as np
from lightning_trav_deploy.onboard import cli, model_constraints, scene_cost

from lightning_trav.benchmark.learned import LearnedCostmap
from lightning_trav.benchmark.runner import Method, planner_cost
from lightning_trav.data.scene import load_scene
from lightning_trav.runtime.constraints import Constraints
from lightning_trav.runtime.costmap_io import read_costmap
from lightning_trav.runtime.session import ModelSession
from tests.deploy.onnx_models import make_tiny_onnx

RECORDED = {"max_step_m": 2.0, "no_lidar": "unknown", "dilate_cells": 1}


def test_benchmark_and_deploy_build_the_same_cost(prepared_scenes, tmp_path) -> None:
    model = make_tiny_onnx(tmp_path / "m.onnx", constraints=RECORDED)
    scene = load_scene(prepared_scenes / "s01")
    lc = LearnedCostmap(model)
    assert lc.constraints == Constraints.from_dict(RECORDED)
    bench = planner_cost(Method("learned", "learned", lc.costmap), scene, lc.constraints)
    session = ModelSession(model)
    c, source = model_constraints(session)
    assert c == lc.constraints and source == "model metadata"
    robot = scene_cost(session, scene, c)
    assert bench.dtype == robot.dtype == np.float64
    np.testing.assert_array_equal(bench, robot)  # NaN where unknown, in the same cells
    assert np.isnan(robot).any() and (robot == 1.0).any()
    # what onboard writes is that array (as float32) and says where the thresholds came from
    out = tmp_path / "out"
    assert cli(["--model", str(model), "--scene", str(prepared_scenes / "s01"), "--out", str(out), "--no-png"]) == 0
    written, _ = read_costmap(out / "costmap.tif")
    np.testing.assert_array_equal(written, robot.astype(np.float32))
    summary = json.loads((out / "summary.json").read_text())
    assert summary["constraints"] == Constraints.from_dict(RECORDED).to_dict()
    assert summary["constraints_source"] == "model metadata"


def test_a_flag_overrides_the_models_thresholds(prepared_scenes, tmp_path) -> None:
    model = make_tiny_onnx(tmp_path / "m.onnx", constraints=RECORDED)
    out = tmp_path / "out"
    assert cli(["--model", str(model), "--scene", str(prepared_scenes / "s01"), "--out", str(out), "--no-png",
                "--no-lidar", "free", "--dilate-cells", "0"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["constraints"] == Constraints(max_step_m=2.0).to_dict() and summary["unknown_cells"] == 0
    assert summary["constraints_source"] == "model metadata, overridden by flags"
