"""A session of only the outputs a map needs: the nodes they do not need are gone, their values unchanged."""

from __future__ import annotations

import numpy as np
import onnx
import pytest

from lightning_trav import InputError
from lightning_trav.runtime.session import ModelSession
from lightning_trav.runtime.subgraph import keep_outputs


def test_traversability_only_session_equals_the_full_graph(tiny_model) -> None:
    full = ModelSession(tiny_model)
    t_only = ModelSession(tiny_model, outputs=("traversability",))
    assert t_only.output_names == ["traversability"] and t_only.input_names == ["image", "lidar"]
    rng = np.random.default_rng(0)
    image = rng.random((1, 3, 2 * 40, 2 * 56), dtype=np.float32)
    lidar = rng.random((1, 8, 40, 56), dtype=np.float32)
    np.testing.assert_array_equal(t_only.traversability(image, lidar), full.traversability(image, lidar))
    assert list(t_only.run(image, lidar)) == ["traversability"]
    assert t_only.meta == full.meta  # the metadata travels with the reduced graph


def test_keep_outputs_drops_the_goal_branch(tiny_model) -> None:
    model = keep_outputs(onnx.load(str(tiny_model)), ["traversability"])
    onnx.checker.check_model(model, full_check=True)
    assert [n.op_type for n in model.graph.node] == ["Conv", "Conv", "Add", "Sigmoid"]  # path_logits' Adds gone
    assert {i.name for i in model.graph.input} == {"image", "lidar"}
    with pytest.raises(ValueError, match="no output"):
        keep_outputs(onnx.load(str(tiny_model)), ["costs"])


def test_unknown_output_is_an_input_error(tiny_model) -> None:
    with pytest.raises(InputError, match="no output"):
        ModelSession(tiny_model, outputs=("costs",))


def test_onboard_runs_only_the_traversability_graph(prepared_scenes, tmp_path) -> None:
    """The onboard CLI never computes path_logits: a model whose goal branch cannot run still maps and plans."""
    from lightning_trav_deploy.onboard import cli

    from tests.deploy.onnx_models import make_tiny_onnx

    model = onnx.load(str(make_tiny_onnx(tmp_path / "tiny.onnx")))
    p1 = next(n for n in model.graph.node if n.output[0] == "p1")
    p1.input[1] = "image"  # (1, 1, H, W) + (1, 3, 2H, 2W): fails at run time if this node runs
    broken = tmp_path / "broken_goal_branch.onnx"
    onnx.save(model, str(broken))
    sc = prepared_scenes / "s00"
    with pytest.raises(Exception, match="(?i)broadcast|shape|dimension"):
        ModelSession(broken).run(np.zeros((1, 3, 64, 64), np.float32), np.zeros((1, 8, 32, 32), np.float32))
    assert cli(["--model", str(broken), "--scene", str(sc), "--out", str(tmp_path / "out"), "--tile", "32",
                "--no-png"]) == 0
    assert (tmp_path / "out" / "costmap.tif").is_file()
