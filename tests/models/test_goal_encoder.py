"""Goal encoder geometry: soft-argmax centroids, presence and the distance maps."""

from __future__ import annotations

import math

import pytest
import torch

from lightning_trav.data.training.heatmaps import gaussian_heatmap
from lightning_trav.models.goal_encoder import DISTANCE_UNIT_CELLS, GoalEncoder, soft_centroid


def _hm(h: int, w: int, cell) -> torch.Tensor:
    return torch.from_numpy(gaussian_heatmap((h, w), cell)).view(1, 1, h, w)


def test_soft_centroid_finds_the_blob():
    r, c, present = soft_centroid(_hm(40, 60, (12.0, 37.5)))
    assert float(r) == pytest.approx(12.0, abs=1e-3)
    assert float(c) == pytest.approx(37.5, abs=1e-3)
    assert float(present) == 1.0


def test_empty_heatmap_is_absent():
    _, _, present = soft_centroid(torch.zeros(2, 1, 8, 8))
    assert present.flatten().tolist() == [0.0, 0.0]
    geo = GoalEncoder(stride=4).geometry(torch.zeros(1, 1, 16, 16), _hm(16, 16, (3, 3)), (4, 4))
    assert torch.all(geo[:, 0] == 0) and torch.all(geo[:, 2] == 0)  # no start: its maps vanish
    assert torch.all(geo[:, 1] > 0)


def test_distance_maps_by_hand():
    enc = GoalEncoder(stride=4)
    start, goal = _hm(32, 32, (5.5, 5.5)), _hm(32, 32, (5.5, 25.5))
    geo = enc.geometry(start, goal, (8, 8))
    # fusion cell (1, 1) is centred on full-res (5.5, 5.5) = the start; (1, 6) on (5.5, 25.5)
    assert float(geo[0, 0, 1, 1]) == pytest.approx(0.0, abs=1e-3)
    assert float(geo[0, 1, 1, 1]) == pytest.approx(20.0 / DISTANCE_UNIT_CELLS, rel=1e-3)
    # on the start-goal segment the detour excess is 0; off it, d_s + d_g - |s g|
    assert float(geo[0, 2, 1, 3]) == pytest.approx(0.0, abs=1e-3)
    d_s, d_g = math.hypot(12, 8), math.hypot(12, 12)
    assert float(geo[0, 2, 4, 3]) == pytest.approx(
        (d_s + d_g - 20.0) / DISTANCE_UNIT_CELLS, rel=1e-3
    )


def test_output_shape_non_square():
    out = GoalEncoder(out_channels=32, stride=4)(_hm(20, 36, (2, 2)), _hm(20, 36, (18, 30)))
    assert out.shape == (1, 32, 5, 9)
