"""Output heads: a two-stage conv block to one logit channel at the grid of its input features."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from lightning_trav.models.fpn import conv_norm_act


class Head(nn.Module):
    """(B, C, h, w) -> (B, 1, H, W) logits: conv-norm-relu x2, 1x1, bilinear to ``size``.

    Upsampling the logits (not the probabilities) keeps the sigmoid output in [0, 1] and the
    map sharp at corridor edges.
    """

    def __init__(self, in_channels: int, hidden: int = 64) -> None:
        super().__init__()
        self.stage1 = conv_norm_act(in_channels, hidden)
        self.stage2 = conv_norm_act(hidden, hidden // 2)
        self.out = nn.Conv2d(hidden // 2, 1, 1)

    def logits(self, x: torch.Tensor) -> torch.Tensor:
        """Logits at the fusion grid (the path head reads T's coarse logit from here)."""
        return self.out(self.stage2(self.stage1(x)))

    def forward(self, x: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
        """Features at the fusion grid -> logits at ``size``."""
        return upsample(self.logits(x), size)


def upsample(x: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """Bilinear resize to ``size`` (taken from the input's shape, so it exports with dynamic sizes)."""
    return F.interpolate(x, size=size, mode="bilinear", align_corners=False)
