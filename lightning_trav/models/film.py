"""Spatially-varying FiLM fusion of imagery into LiDAR features, and the post-fusion refinement."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from lightning_trav.models.fpn import conv_norm_act, norm2d


class SpatialFiLM(nn.Module):
    """Imagery features predict per-cell gamma and beta: F = F_lidar * (1 + gamma_max * tanh(gamma)) + beta.

    The last conv starts at zero so the fused map starts equal to the LiDAR features: imagery
    can only modulate geometry, and early training is not dominated by random imagery weights.
    """

    def __init__(
        self,
        image_channels: int = 64,
        feat_channels: int = 64,
        hidden: int = 64,
        gamma_max: float = 1.0,
    ) -> None:
        super().__init__()
        self.body = conv_norm_act(image_channels, hidden)
        self.out = nn.Conv2d(hidden, 2 * feat_channels, 1)
        nn.init.zeros_(self.out.weight)
        nn.init.zeros_(self.out.bias)
        self.gamma_max = gamma_max

    def forward(self, feat: torch.Tensor, image_feat: torch.Tensor) -> torch.Tensor:
        """feat, image_feat at the same (h, w) -> modulated feat."""
        gamma, beta = self.out(self.body(image_feat)).chunk(2, dim=1)
        return feat * (1.0 + self.gamma_max * torch.tanh(gamma)) + beta


class ResidualBlock(nn.Module):
    """x + conv-norm-relu-conv-norm(x), then ReLU (3x3 convs, optionally dilated)."""

    def __init__(self, channels: int, dilation: int = 1) -> None:
        super().__init__()
        self.body = nn.Sequential(
            nn.Conv2d(channels, channels, 3, padding=dilation, dilation=dilation, bias=False),
            norm2d(channels),
            nn.ReLU(inplace=True),
            nn.Conv2d(channels, channels, 3, padding=dilation, dilation=dilation, bias=False),
            norm2d(channels),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Residual refinement."""
        return F.relu(x + self.body(x))


class Refinement(nn.Sequential):
    """Post-fusion refinement: ``n_blocks`` residual blocks, every second one dilated (x2).

    The dilation widens the receptive field at the coarse fusion grid cheaply.
    """

    def __init__(self, channels: int = 64, n_blocks: int = 2) -> None:
        super().__init__(
            *[ResidualBlock(channels, dilation=1 if i % 2 == 0 else 2) for i in range(n_blocks)]
        )
