"""The T-to-cost calibration is one map: the benchmark, onboard, replan and the ROS node plan the same cost alike."""

from __future__ import annotations

import json

import numpy as np
import pytest
from lightning_trav_deploy.onboard import cli, model_calibration, model_constraints, scene_cost
from lightning_trav_deploy.replan import build_parser as replan_parser
from lightning_trav_deploy.replan import costmap_planner

from lightning_trav.benchmark.learned import LearnedCostmap
from lightning_trav.benchmark.runner import Method, RunConfig, planner_cost, run_benchmark
from lightning_trav.data.scene import load_scene
from lightning_trav.planning import DEFAULTS, PlannerSettings
from lightning_trav.runtime.calibration import IDENTITY, Calibration
from lightning_trav.runtime.costmap_io import costmap_calibration, read_costmap
from lightning_trav.runtime.session import ModelSession
from tests.deploy.onnx_models import make_tiny_onnx

CAL = {"gamma": 2.0, "length_weight": 0.2, "tuned_on": "test", "n_trajectories": 3}


def _onboard(model, scene, out, *flags) -> dict:
    assert cli(["--model", str(model), "--scene", str(scene), "--out", str(out), "--no-png", "--k", "1", *flags]) == 0
    return json.loads((out / "summary.json").read_text())


def test_benchmark_and_onboard_give_the_same_calibrated_cost(prepared_scenes, tmp_path) -> None:
    model = make_tiny_onnx(tmp_path / "m.onnx", calibration=CAL)
    scene = load_scene(prepared_scenes / "s01")
    lc = LearnedCostmap(model)
    assert lc.calibration == Calibration.from_dict(CAL)
    session = ModelSession(model)
    bench = planner_cost(Method("learned", "learned", lc.costmap), scene, model_constraints(session)[0])
    cal, source = model_calibration(session)
    assert cal == lc.calibration and source == "model metadata"
    robot = scene_cost(session, scene, model_constraints(session)[0], calibration=cal)
    np.testing.assert_array_equal(bench, robot)
    plain = scene_cost(session, scene, model_constraints(session)[0])  # 1 - T
    finite = np.isfinite(plain) & (plain < 1.0)
    np.testing.assert_allclose(robot[finite], plain[finite] ** 2, rtol=1e-12)
    # the benchmark plans that model's rows at its calibrated length weight, onboard too, unless a flag says
    assert lc.planner_settings(PlannerSettings()).length_weight == 0.2
    assert lc.planner_settings(PlannerSettings(), 0.07).length_weight == 0.07
    summary = _onboard(model, prepared_scenes / "s01", tmp_path / "out")
    assert summary["calibration"] == Calibration.from_dict(CAL).to_dict()
    assert summary["calibration_source"] == "model metadata" and summary["planner"]["length_weight"] == 0.2
    written, _ = read_costmap(tmp_path / "out" / "costmap.tif")
    np.testing.assert_array_equal(written, robot.astype(np.float32))
    over = _onboard(model, prepared_scenes / "s01", tmp_path / "over", "--length-weight", "0.07")
    assert over["planner"]["length_weight"] == 0.07


def test_replan_and_the_ros_node_plan_a_written_costmap_at_its_length_weight(prepared_scenes, tmp_path) -> None:
    model = make_tiny_onnx(tmp_path / "m.onnx", calibration=CAL)
    _onboard(model, prepared_scenes / "s01", tmp_path / "out")
    costmap = tmp_path / "out" / "costmap.tif"
    assert costmap_calibration(costmap).length_weight == 0.2
    assert costmap_planner(replan_parser().parse_args(["--costmap", str(costmap)])).settings.length_weight == 0.2
    args = replan_parser().parse_args(["--costmap", str(costmap), "--length-weight", "0.01"])
    assert costmap_planner(args).settings.length_weight == 0.01
    # a flag given to onboard is what the costmap records, so replanning on it plans as onboard did
    _onboard(model, prepared_scenes / "s01", tmp_path / "flag", "--length-weight", "0.07")
    assert costmap_calibration(tmp_path / "flag" / "costmap.tif").length_weight == 0.07
    pytest.importorskip("rclpy")
    from lightning_trav_deploy.ros2 import build_parser, load_costmap

    *_, lw = load_costmap(build_parser().parse_args(["--costmap", str(costmap)]))
    assert lw == 0.2
    cost, _, _, lw = load_costmap(build_parser().parse_args(["--model", str(model), "--scene",
                                                             str(prepared_scenes / "s01")]))
    written, _ = read_costmap(costmap)
    assert lw == 0.2 and np.array_equal(cost.astype(np.float32), written, equal_nan=True)


def test_a_model_without_calibration_plans_as_before(prepared_scenes, tmp_path) -> None:
    model = make_tiny_onnx(tmp_path / "m.onnx")
    session = ModelSession(model)
    assert session.meta.calibration == {} and model_calibration(session)[0] is IDENTITY
    assert LearnedCostmap(model).calibration is IDENTITY
    summary = _onboard(model, prepared_scenes / "s01", tmp_path / "out")
    assert summary["calibration"] == {} and summary["planner"]["length_weight"] == DEFAULTS.length_weight
    assert costmap_calibration(tmp_path / "out" / "costmap.tif").length_weight == DEFAULTS.length_weight
    # --no-calibration: a calibrated model's cost is its plain 1 - T at the default length weight
    cal_model = make_tiny_onnx(tmp_path / "c.onnx", calibration=CAL)
    off = _onboard(cal_model, prepared_scenes / "s01", tmp_path / "off", "--no-calibration")
    assert off["calibration"] == {} and off["planner"]["length_weight"] == DEFAULTS.length_weight
    a, _ = read_costmap(tmp_path / "out" / "costmap.tif")
    b, _ = read_costmap(tmp_path / "off" / "costmap.tif")
    np.testing.assert_array_equal(a, b)  # same weights (seed 0): the same 1 - T


def test_the_benchmark_plans_each_learned_row_at_its_calibrated_length_weight(prepared_scenes, tmp_path) -> None:
    # cost-seeking enough that the routes leave the scene's road (at 1 - T they follow it)
    cal = make_tiny_onnx(tmp_path / "cal.onnx", calibration={"gamma": 4.0, "length_weight": 0.001})
    plain = make_tiny_onnx(tmp_path / "plain.onnx")
    dirs = [prepared_scenes / "s01"]
    cfg = RunConfig(settings=PlannerSettings(k=1, mode="exact"), figures=False, progress=False)
    models = [LearnedCostmap(cal, name="cal"), LearnedCostmap(plain, name="plain"),
              LearnedCostmap(cal, name="off", calibrated=False)]
    res = run_benchmark(dirs, tmp_path / "b", builtins=(), learned=models, config=cfg)
    doc = json.loads((tmp_path / "b" / "table.json").read_text())
    assert doc["calibrations"]["cal"]["length_weight_planned"] == 0.001
    assert doc["calibrations"]["plain"] == {"length_weight_planned": DEFAULTS.length_weight}
    assert doc["calibrations"]["off"] == {"length_weight_planned": DEFAULTS.length_weight}
    by = {}
    for r in res.rows:
        by.setdefault(r.method, []).append(r.d_frechet_1_m)
    assert by["plain"] == by["off"]  # the same model uncalibrated is the plain row
    assert by["cal"] != by["plain"]  # calibrated: other routes
    # --length-weight given: every learned row plans at it
    cfg2 = RunConfig(settings=PlannerSettings(k=1, mode="exact", length_weight=0.2), figures=False, progress=False,
                     length_weight_given=0.2)
    res2 = run_benchmark(dirs, tmp_path / "b2", builtins=(), learned=[LearnedCostmap(plain, name="plain")],
                         config=cfg2)
    doc2 = json.loads((tmp_path / "b2" / "table.json").read_text())
    assert doc2["calibrations"]["plain"]["length_weight_planned"] == 0.2 and res2.rows
