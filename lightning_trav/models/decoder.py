"""U-Net-style decoder: the coarse fused features F back to the LiDAR grid with a full-resolution skip."""

from __future__ import annotations

import torch
from torch import nn

from lightning_trav.models.fpn import conv_norm_act
from lightning_trav.models.heads import upsample


class UNetDecoder(nn.Module):
    """(F at the fusion grid, LiDAR features at the LiDAR grid) -> (B, width, H, W).

    F is narrowed to ``width`` channels at the coarse grid (cheap) and resized bilinearly; the
    full-resolution LiDAR features are narrowed by a 1x1 conv and joined to it, and two 3x3 convs
    at full resolution put back what the pooling to the fusion grid removed: streams, ditches and
    pond rims one to three cells wide. The skip carries LiDAR/OSM only, so T stays goal-agnostic.
    """

    def __init__(self, feat_channels: int = 64, skip_channels: int = 64, width: int = 32) -> None:
        super().__init__()
        self.reduce = conv_norm_act(feat_channels, width, k=1)
        self.skip = conv_norm_act(skip_channels, width, k=1)
        self.fuse = nn.Sequential(conv_norm_act(2 * width, width), conv_norm_act(width, width))

    def forward(self, feat: torch.Tensor, skip: torch.Tensor) -> torch.Tensor:
        """Coarse F and full-resolution skip features -> decoded features at the skip's grid."""
        up = upsample(self.reduce(feat), (skip.shape[-2], skip.shape[-1]))
        return self.fuse(torch.cat([up, self.skip(skip)], dim=1))
