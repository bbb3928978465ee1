"""Start/goal conditioning of the path head: heatmaps -> 2-layer CNN -> 32 channels.

A local CNN over two Gaussian blobs cannot tell a cell 300 cells away in which direction the
goal lies, so besides the pooled heatmaps the CNN also sees three geometric maps computed from
the heatmaps' soft-argmax centroids (differentiable, no data-dependent control flow, so it
exports to ONNX): distance to start, distance to goal and the detour excess
``d_start + d_goal - |start - goal|`` (the ellipse family every start-goal corridor lives in).
An empty heatmap (goal outside the tile, or unconditioned use) zeroes its geometric maps.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

# Distances are expressed in units of this many LiDAR cells, the same in training and in
# tiled deployment (normalising by the tile size would change meaning with the tile).
DISTANCE_UNIT_CELLS = 128.0
# A heatmap with less total mass than this (in cells) counts as absent.
MIN_MASS = 1e-3


def soft_centroid(hm: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(B,1,H,W) heatmap -> (row, col) centroid in cells (B,1,1,1 each) and presence in [0,1]."""
    h, w = hm.shape[-2:]
    mass = hm.sum(dim=(-2, -1), keepdim=True)
    rows = torch.arange(h, dtype=hm.dtype, device=hm.device).view(1, 1, h, 1)
    cols = torch.arange(w, dtype=hm.dtype, device=hm.device).view(1, 1, 1, w)
    denom = mass.clamp_min(MIN_MASS)
    r = (hm * rows).sum(dim=(-2, -1), keepdim=True) / denom
    c = (hm * cols).sum(dim=(-2, -1), keepdim=True) / denom
    present = (mass / MIN_MASS).clamp(0.0, 1.0)
    return r, c, present


class GoalEncoder(nn.Module):
    """(start, goal) heatmaps (B,1,H,W) -> (B, out_channels, H/stride, W/stride)."""

    def __init__(self, out_channels: int = 32, stride: int = 4, hidden: int = 32) -> None:
        super().__init__()
        self.stride = stride
        self.net = nn.Sequential(
            nn.Conv2d(5, hidden, 3, padding=1),
            nn.ReLU(inplace=True),
            nn.Conv2d(hidden, out_channels, 3, padding=1),
            nn.ReLU(inplace=True),
        )

    def geometry(
        self, start: torch.Tensor, goal: torch.Tensor, size: tuple[int, int]
    ) -> torch.Tensor:
        """(B,3,h,w) distance-to-start, distance-to-goal and detour excess on the fusion grid."""
        rs, cs, ps = soft_centroid(start)
        rg, cg, pg = soft_centroid(goal)
        h, w = size
        s = float(self.stride)
        # Fusion cell centres in full-resolution cell coordinates.
        rows = (
            torch.arange(h, dtype=start.dtype, device=start.device).view(1, 1, h, 1) + 0.5
        ) * s - 0.5
        cols = (
            torch.arange(w, dtype=start.dtype, device=start.device).view(1, 1, 1, w) + 0.5
        ) * s - 0.5
        d_s = torch.sqrt((rows - rs) ** 2 + (cols - cs) ** 2 + 1e-6) / DISTANCE_UNIT_CELLS
        d_g = torch.sqrt((rows - rg) ** 2 + (cols - cg) ** 2 + 1e-6) / DISTANCE_UNIT_CELLS
        d_sg = torch.sqrt((rs - rg) ** 2 + (cs - cg) ** 2 + 1e-6) / DISTANCE_UNIT_CELLS
        excess = (d_s + d_g - d_sg) * ps * pg
        return torch.cat([d_s * ps, d_g * pg, excess], dim=1)

    def forward(self, start: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        """Heatmaps at full resolution -> goal features at the fusion grid."""
        hm = torch.cat([start, goal], dim=1)
        # Pooled blobs keep their peak near 1 (x stride^2 / max would be value-dependent).
        pooled = F.max_pool2d(hm, self.stride) if self.stride > 1 else hm
        geo = self.geometry(start, goal, tuple(pooled.shape[-2:]))
        return self.net(torch.cat([pooled, geo], dim=1))
