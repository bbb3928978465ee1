"""The learned costmap from a Lightning checkpoint: the shared tiled inference, imagery rescaled."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from lightning_trav.benchmark.learned import LearnedCostmap, parse_model_spec  # noqa: E402
from lightning_trav.data.channels import build_lidar_stack, rgb_to_float  # noqa: E402
from lightning_trav.data.scene import load_scene  # noqa: E402
from lightning_trav.models.network import HPARAMS_KEY, STATE_PREFIX, build_network  # noqa: E402
from tests.helpers.trained_like import spread_weights  # noqa: E402


def _checkpoint(path, image_scale: int):
    cfg = {"image_encoder": "small_cnn", "image_scale": image_scale, "feat_channels": 8, "goal_channels": 4,
           "n_refine": 1}
    torch.manual_seed(0)
    net = spread_weights(build_network(**cfg), seed=1)  # trained-like: the imagery moves T
    state = {f"{STATE_PREFIX}{k}": v for k, v in net.state_dict().items()}
    torch.save({"state_dict": state, "hyper_parameters": {HPARAMS_KEY: cfg}}, path)
    return net


def test_parse_model_spec():
    assert parse_model_spec("runs/a.ckpt") == ("learned", parse_model_spec("runs/a.ckpt")[1])
    name, path = parse_model_spec("A=runs/a.ckpt")
    assert name == "A" and str(path) == "runs/a.ckpt"


@pytest.mark.parametrize("image_scale", [2, 1])
def test_checkpoint_costmap_matches_the_network(tmp_path, prepared_scenes, image_scale):
    scene = load_scene(min(prepared_scenes.glob("s*")))
    net = _checkpoint(tmp_path / "m.ckpt", image_scale)
    lc = LearnedCostmap(tmp_path / "m.ckpt", name="A")
    cost = lc.costmap(scene)
    assert cost.shape == scene.grid.shape and cost.dtype == np.float64
    assert np.isfinite(cost).all() and 0 <= cost.min() and cost.max() < 1
    img = rgb_to_float(scene.rgb)
    if image_scale != scene.meta.img_factor:  # 2x2 block mean = area resampling of the 2x imagery
        img = img.reshape(3, 64, 2, 64, 2).mean(axis=(2, 4))
    lidar = build_lidar_stack(scene.rasters, scene.meta.height_offset)
    with torch.inference_mode():
        t = net(torch.from_numpy(img)[None], torch.from_numpy(lidar)[None])["traversability"][0, 0].numpy()
    np.testing.assert_allclose(cost, 1.0 - t, atol=1e-5)
    assert np.ptp(t) > 0.3  # a map worth comparing: T varies over the scene ...
    with torch.inference_mode():  # ... and the imagery's orientation matters to it
        t_ns = net(torch.from_numpy(img[:, ::-1].copy())[None], torch.from_numpy(lidar)[None])["traversability"]
    assert np.abs(t_ns[0, 0].numpy() - t).mean() > 0.01
