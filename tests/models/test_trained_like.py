"""The trained-like test networks really have a trained model's spread (tests/helpers/trained_like.py)."""

from __future__ import annotations

import pytest
import torch

from lightning_trav.models.network import build_network
from tests.export.conftest import SMALL_NET, TINY_DINO_NET
from tests.helpers.trained_like import spread_stats, spread_weights


@pytest.mark.parametrize("cfg", [SMALL_NET, TINY_DINO_NET], ids=["small_cnn", "tiny_dinov3"])
def test_spread_weights_give_wide_t_and_live_imagery(cfg: dict) -> None:
    torch.manual_seed(0)
    net = build_network(**cfg).eval()
    flat = spread_stats(net)
    # untrained: FiLM starts at zero (imagery has no effect at all) and T is flat
    assert flat["std"] < 0.01 and flat["bgr_effect"] == 0.0 and flat["zero_image_effect"] == 0.0
    s = spread_stats(spread_weights(net, seed=0))
    assert s["std"] > 0.15 and s["range"] > 0.7  # T spans most of [0, 1] on unseen inputs
    for k in ("bgr_effect", "zero_image_effect", "flip_ns_effect", "lidar_effect"):
        assert s[k] > 0.05, (k, s)  # imagery (and LiDAR) move T by several percent on average
