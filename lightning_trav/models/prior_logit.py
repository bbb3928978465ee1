"""PriorLogit: the logit of the LiDAR priors' blend, the starting point of T with ``t_param: residual_prior``.

T = sigmoid(logit(clamp(P, eps, 1 - eps)) + delta): P is ``priors.priors_blend`` of the LiDAR
channels (the function behind the benchmark's ``priors`` row, with the loss's default weights)
and delta the T head's output, whose last layer starts at zero, so an untrained network's T is
the priors map and training learns only the correction. Without it T starts near 0.5
everywhere, and the measured route quality on unseen worlds was worse after training than the
priors alone (docs/results.md, "Learning must improve the map").
"""

from __future__ import annotations

import torch
from torch import nn

from lightning_trav.losses.options import LossWeights
from lightning_trav.priors import priors_blend

# P is clamped to [eps, 1 - eps] before the logit: |logit| <= 4.6, where sigmoid' is still 1 % of
# its peak, so the MSE prior/anchor terms can move saturated cells (a smaller eps makes them stuck).
PRIOR_EPS = 0.01
# Fixed height-gradient normalisation (m per cell) of the network's height prior, in place of the
# loss's per-crop 95th percentile: a cell's P then does not depend on the crop, tile or scene
# around it (tiled prediction and ONNX export give the same map). Measured: the median over the
# synthetic worlds' scenes of the whole-scene 95th percentile of |grad h| (5.61 m per cell on a
# 6-scene training world, 5.40 on a 4-scene unseen one; docs/results.md). The height channel is
# the surface model, so canopy and building edges set this percentile, not the ground's slope.
PRIOR_HEIGHT_SCALE_M = 5.5


class PriorLogit(nn.Module):
    """(B, 8, H, W) LiDAR stack -> (B, 1, H, W) logit(clamp(P, eps, 1 - eps)); no parameters."""

    def __init__(self, eps: float = PRIOR_EPS, height_scale: float = PRIOR_HEIGHT_SCALE_M) -> None:
        super().__init__()
        w = LossWeights()
        self.weights = (w.intensity, w.slope, w.height)
        self.eps = float(eps)
        self.height_scale = float(height_scale)

    def prior(self, lidar: torch.Tensor) -> torch.Tensor:
        """P clamped to [eps, 1 - eps] (what an untrained residual network's T equals)."""
        p = priors_blend(lidar, self.weights, height_scale=self.height_scale)
        return p.clamp(self.eps, 1.0 - self.eps)

    def forward(self, lidar: torch.Tensor) -> torch.Tensor:
        """The logit of ``prior(lidar)``; no gradient reaches the inputs' channels (they are data)."""
        p = self.prior(lidar)
        return torch.log(p) - torch.log1p(-p)
