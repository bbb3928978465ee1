"""The real network predicts the same T whether a scene is run whole or in overlapping tiles."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lightning_trav.inference import tiled_predict
from lightning_trav.models.network import build_network


@pytest.mark.parametrize("decoder", ["bilinear", "unet"])
def test_tiled_equals_whole_scene_away_from_borders(decoder: str) -> None:
    torch.manual_seed(0)
    net = build_network(image_encoder="small_cnn", image_scale=2, fusion_stride=4, decoder=decoder)
    with torch.no_grad():
        net.trav_head.out.weight.mul_(10.0)  # untrained, T spans ~1e-3: spread it so the check has room
    # a few training-mode passes give BatchNorm non-trivial running statistics
    net.train()
    with torch.no_grad():
        for _ in range(3):
            net(torch.rand(2, 3, 128, 128), torch.randn(2, 8, 64, 64))
    net.eval()
    rng = np.random.default_rng(0)
    h = w = 192
    image = rng.random((3, 2 * h, 2 * w), dtype=np.float32)
    lidar = rng.standard_normal((8, h, w)).astype(np.float32)

    def run(img: np.ndarray, lid: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return net(torch.from_numpy(img), torch.from_numpy(lid))["traversability"].numpy()

    whole = run(image[None], lidar[None])[0, 0]
    tiled = tiled_predict(run, image, lidar, image_scale=2, tile=96, overlap=48,
                          multiple=net.size_multiple)
    inner = (slice(16, h - 16), slice(16, w - 16))
    assert tiled.shape == whole.shape
    assert float(np.abs(tiled - whole)[inner].max()) < 1e-2
    assert float(whole.std()) > 1e-3  # the check is not vacuous
