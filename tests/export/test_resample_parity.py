"""deploy's numpy imagery resampling equals the torch one training uses (dataset.resample_imagery)."""

from __future__ import annotations

import numpy as np
import pytest
from lightning_trav_deploy.imagery import imagery_at_scale

from lightning_trav.data.channels import rgb_to_float
from lightning_trav.data.training.dataset import resample_imagery


@pytest.mark.parametrize(
    "img_factor,scale", [(4, 2), (1, 2), (2, 4), (3, 1), (2, 2), (5, 2), (5, 4), (4, 5), (2, 3), (8, 3)]
)
def test_imagery_resampling_matches_training(img_factor: int, scale: int) -> None:
    h, w = 7, 11
    rgb = np.random.default_rng(0).integers(0, 256, (3, h * img_factor, w * img_factor), dtype=np.uint8)
    ours = imagery_at_scale(rgb, img_factor, scale, "test")
    ref = resample_imagery(rgb_to_float(rgb), (h * scale, w * scale)).numpy()
    ours = ours.astype(np.float32) / 255.0 if ours.dtype == np.uint8 else ours
    assert ours.shape == ref.shape and np.abs(ours - ref).max() < 1e-5
