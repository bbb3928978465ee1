"""A tiny hand-written ONNX traversability model (no torch) with lightning_trav metadata, for deploy tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

from lightning_trav.data.channels import LIDAR_CHANNELS
from lightning_trav.runtime.metadata import ModelMeta


def make_tiny_onnx(path: Path, image_scale: int = 2, tile: int = 32, fixed_tile: bool = False,
                   g_res: float | None = 1.0, seed: int = 0, opset: int = 18, lethal_water: bool = False,
                   lidar_channels: list[str] | None = None, constraints: dict | None = None,
                   g_res_range: list[float] | None = None, calibration: dict | None = None) -> Path:
    """T = sigmoid(conv3x3(lidar) + conv_s(image)); path_logits = conv3x3(lidar) + start + goal.

    ``lethal_water``: T is exactly 0 (cost 1, lethal) on and next to OSM water cells.
    ``constraints``: the hard-constraint thresholds recorded in the metadata (None: none, as in
    a model exported before they were).
    ``calibration``: the T-to-cost calibration recorded (None: none).
    """
    rng = np.random.default_rng(seed)
    c = len(lidar_channels or LIDAR_CHANNELS)
    s = image_scale
    w_lidar = (0.3 * rng.standard_normal((1, c, 3, 3))).astype(np.float32)
    if lethal_water:
        w_lidar[0, LIDAR_CHANNELS.index("osm_water")] = -1e4  # sigmoid underflows to exactly 0
    h = w = tile if fixed_tile else None
    dims = (lambda k: [1, k, h, w]) if fixed_tile else (lambda k: [1, k, "H", "W"])
    img_dims = [1, 3, h * s, w * s] if fixed_tile else [1, 3, "Hi", "Wi"]
    inits = [
        numpy_helper.from_array(w_lidar, "w_lidar"),
        numpy_helper.from_array((0.3 * rng.standard_normal((1, 3, s, s))).astype(np.float32), "w_image"),
        numpy_helper.from_array(np.array([0.2], np.float32), "b"),
    ]
    nodes = [
        helper.make_node("Conv", ["lidar", "w_lidar", "b"], ["zl"], pads=[1, 1, 1, 1]),
        helper.make_node("Conv", ["image", "w_image"], ["zi"], strides=[s, s]),
        helper.make_node("Add", ["zl", "zi"], ["z"]),
        helper.make_node("Sigmoid", ["z"], ["traversability"]),
        helper.make_node("Add", ["zl", "start"], ["p1"]),
        helper.make_node("Add", ["p1", "goal"], ["path_logits"]),
    ]
    graph = helper.make_graph(
        nodes, "tiny_trav",
        [helper.make_tensor_value_info("image", TensorProto.FLOAT, img_dims),
         helper.make_tensor_value_info("lidar", TensorProto.FLOAT, dims(c)),
         helper.make_tensor_value_info("start", TensorProto.FLOAT, dims(1)),
         helper.make_tensor_value_info("goal", TensorProto.FLOAT, dims(1))],
        [helper.make_tensor_value_info("traversability", TensorProto.FLOAT, dims(1)),
         helper.make_tensor_value_info("path_logits", TensorProto.FLOAT, dims(1))],
        inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", opset)])
    model.ir_version = 10
    meta = ModelMeta(
        lidar_channels=list(lidar_channels or LIDAR_CHANNELS),
        image_mean=[0.485, 0.456, 0.406],
        image_std=[0.229, 0.224, 0.225],
        image_scale=s,
        g_res=g_res,
        g_res_range=g_res_range,
        tile=tile,
        fixed_tile=fixed_tile,
        multiple=1,
        opset=opset,
        exporter="onnx.helper",
        training_config_hash="test",
        version="test",
        constraints=dict(constraints or {}),
        calibration=dict(calibration or {}),
    )
    onnx.helper.set_model_props(model, meta.to_props())
    onnx.checker.check_model(model, full_check=True)
    onnx.save(model, path)
    return path
