"""Feature pyramid decoding: multi-level backbone features -> one map at the finest level."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


def norm2d(channels: int) -> nn.Module:
    """The network's normalisation: BatchNorm, a fixed per-channel affine map at inference.

    GroupNorm/LayerNorm normalise over the spatial extent of whatever input they
    get, so a tiled prediction (deploy, benchmark) would differ from a whole-scene one by up to
    ~0.1 in T; BatchNorm in eval mode makes tiles agree to float precision.
    """
    return nn.BatchNorm2d(channels)


def conv_norm_act(cin: int, cout: int, k: int = 3, stride: int = 1) -> nn.Sequential:
    """Conv -> norm2d -> ReLU."""
    return nn.Sequential(
        nn.Conv2d(cin, cout, k, stride=stride, padding=k // 2, bias=False),
        norm2d(cout),
        nn.ReLU(inplace=True),
    )


class FPN(nn.Module):
    """Top-down FPN (Lin et al. 2017): the finest level with ``width`` channels.

    Lateral 1x1 convs, upsample-and-add from the coarsest level, 3x3 smoothing.

    Inputs are ordered finest first; upsampling uses the next level's exact size, so odd sizes
    (not powers of two) work and tracing never depends on values.
    """

    def __init__(self, in_channels: list[int], width: int) -> None:
        super().__init__()
        self.lateral = nn.ModuleList(nn.Conv2d(c, width, 1) for c in in_channels)
        self.smooth = conv_norm_act(width, width)

    def forward(self, feats: list[torch.Tensor]) -> torch.Tensor:
        """feats: finest first -> (B, width, h0, w0) at the finest level."""
        x = self.lateral[-1](feats[-1])
        for i in range(len(feats) - 2, -1, -1):
            lat = self.lateral[i](feats[i])
            x = lat + F.interpolate(x, size=lat.shape[-2:], mode="bilinear", align_corners=False)
        return self.smooth(x)


class SimplePyramid(nn.Module):
    """ViTDet's simple feature pyramid: single-stride ViT levels -> strides x4, x2, x1, x0.5 of the patch grid.

    Deconvolution up, max-pool down; each level is reduced to ``width`` channels first so the
    1024-d tokens are never upsampled.
    """

    def __init__(self, dim: int, n_levels: int, width: int) -> None:
        super().__init__()
        scales = [4, 2, 1, 0.5, 0.25][:n_levels] if n_levels <= 5 else None
        if scales is None:
            raise ValueError("SimplePyramid supports at most 5 levels")
        self.scales = scales
        self.reduce = nn.ModuleList(nn.Conv2d(dim, width, 1) for _ in scales)
        blocks = []
        for s in scales:
            layers: list[nn.Module] = []
            if s >= 2:
                for _ in range(int(s).bit_length() - 1):
                    layers += [
                        nn.ConvTranspose2d(width, width, 2, stride=2),
                        norm2d(width),
                        nn.GELU(),
                    ]
            elif s < 1:
                for _ in range(round(1 / s).bit_length() - 1):
                    layers.append(nn.MaxPool2d(2, ceil_mode=True))
            blocks.append(nn.Sequential(*layers))
        self.resample = nn.ModuleList(blocks)

    def forward(self, levels: list[torch.Tensor]) -> list[torch.Tensor]:
        """levels: shallow to deep, each (B, dim, h, w) -> finest first pyramid."""
        return [rs(red(x)) for x, red, rs in zip(levels, self.reduce, self.resample)]
