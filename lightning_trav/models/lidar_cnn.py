"""LiDAR/OSM stream: learnable per-channel input scaling and a 3-stage full-resolution CNN."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from lightning_trav.data.channels import LIDAR_CHANNELS
from lightning_trav.models.fpn import conv_norm_act

# Initial scale per input channel so that typical values are O(1): heights relative to the
# scene's offset in metres (tens of metres of relief), vegetation height in metres (0..30), steps
# and roughness in metres (mostly < 2), slopes in radians (0..1.5), the rest already in [0, 1].
INITIAL_SCALES = {"height": 0.1, "slope": 1.0, "inv_intensity": 1.0, "dtm": 0.1, "chm": 0.1, "ground_slope": 1.0,
                  "ground_step": 1.0, "ground_roughness": 1.0}


class ChannelScale(nn.Module):
    """x * scale_c + bias_c with learnable per-channel scale and bias."""

    def __init__(self, channels: tuple[str, ...] = LIDAR_CHANNELS) -> None:
        super().__init__()
        init = torch.tensor([INITIAL_SCALES.get(c, 1.0) for c in channels], dtype=torch.float32)
        self.scale = nn.Parameter(init.view(1, -1, 1, 1))
        self.bias = nn.Parameter(torch.zeros(1, len(channels), 1, 1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Per-channel affine map of the raw stack."""
        return x * self.scale + self.bias


class LidarCNN(nn.Module):
    """(B, C, H, W) -> (B, out_channels, H/stride, W/stride): 3 conv stages at full resolution, then average pooling.

    ``full_resolution`` exposes the features before the pooling: the U-Net decoder's skip, which
    keeps fine geometry such as a 1-cell ditch that the pooled fusion grid averages away.
    The full-resolution stages are most of a training step's arithmetic (benchmarks/bench_train_step.py
    --profile), so their ``width`` can be narrower than the fused features: a 1x1 conv at the
    fusion grid (16x fewer cells at stride 4) then widens the pooled features to ``out_channels``.
    """

    def __init__(
        self, channels: tuple[str, ...] = LIDAR_CHANNELS, width: int = 64, stride: int = 4,
        out_channels: int | None = None,
    ) -> None:
        super().__init__()
        self.channels = tuple(channels)
        self.scale = ChannelScale(self.channels)
        self.stage1 = conv_norm_act(len(self.channels), width // 2)
        self.stage2 = conv_norm_act(width // 2, width)
        self.stage3 = nn.Sequential(
            conv_norm_act(width, width), nn.Conv2d(width, width, 3, padding=1)
        )
        self.stride = stride
        self.out_channels = width if out_channels is None else int(out_channels)
        # Only when the widths differ, so a default network's weights are unchanged.
        self.widen = nn.Conv2d(width, self.out_channels, 1) if self.out_channels != width else None

    def full_resolution(self, lidar: torch.Tensor) -> torch.Tensor:
        """Scaled stack -> stage features (stage 3 residual) at the LiDAR grid."""
        x = self.stage2(self.stage1(self.scale(lidar)))
        return F.relu(x + self.stage3(x))

    def pool(self, feats: torch.Tensor) -> torch.Tensor:
        """Full-resolution features -> the fusion grid (average pooling by ``stride``), ``out_channels`` wide."""
        x = F.avg_pool2d(feats, self.stride) if self.stride > 1 else feats
        return x if self.widen is None else self.widen(x)

    def forward(self, lidar: torch.Tensor) -> torch.Tensor:
        """Scaled stack -> features at the fusion grid."""
        return self.pool(self.full_resolution(lidar))
