"""Weak supervision targets for T derived from the inputs: LiDAR priors and corridor masks.

All functions take torch tensors on the LiDAR grid and return maps in [0, 1] (or masks); no
gradient flows through them (they are targets).
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np
import torch
import torch.nn.functional as F

from lightning_trav.data.channels import LIDAR_CHANNELS

CH = {name: i for i, name in enumerate(LIDAR_CHANNELS)}
# Slope Gaussian width (rad): exp(-s^2 / (2 sigma^2)) = 0.5 at s = sigma * sqrt(2 ln 2) = 30.0 deg.
SLOPE_SIGMA = 0.445
# Height-gradient Gaussian width on the percentile-normalised gradient g in [0, 1]:
# 0.5 puts T = 0.5 at g = 0.59 and T = 0.14 at the 95th percentile and above.
HEIGHT_SIGMA = 0.5
HEIGHT_QUANTILE = 0.95


def disk_kernel(radius: int) -> torch.Tensor:
    """(1,1,2r+1,2r+1) float kernel, 1 inside the closed Euclidean disk of ``radius`` cells."""
    r = int(radius)
    yy, xx = torch.meshgrid(torch.arange(-r, r + 1), torch.arange(-r, r + 1), indexing="ij")
    return ((yy**2 + xx**2) <= r * r).float().view(1, 1, 2 * r + 1, 2 * r + 1)


def corridor_mask(traj_mask: torch.Tensor, radius: int = 5) -> torch.Tensor:
    """(B,1,H,W) trajectory cells (> 0) -> float {0,1} mask of cells within ``radius`` of them."""
    m = (traj_mask > 0).to(torch.float32)
    if radius <= 0:
        return m
    k = disk_kernel(radius).to(m.device)
    return (F.conv2d(m, k, padding=radius) > 0.5).to(
        traj_mask.dtype if traj_mask.is_floating_point() else torch.float32
    )


def estimate_class_prior(masks: Iterable[torch.Tensor | np.ndarray], radius: int = 5) -> float:
    """Pi = share of corridor cells (trajectory dilated by ``radius``) over all training cells.

    ``masks``: (H,W), (1,H,W) or (B,1,H,W) trajectory masks of the training crops/scenes; use the
    single-trajectory masks for the goal-conditioned head, the aggregate for ablation E.
    """
    pos, total = 0.0, 0.0
    for m in masks:
        t = torch.as_tensor(np.asarray(m) if not isinstance(m, torch.Tensor) else m)
        while t.ndim < 4:
            t = t.unsqueeze(0)
        c = corridor_mask(t.float(), radius)
        pos += float(c.sum())
        total += float(c.numel())
    if total == 0:
        raise ValueError("estimate_class_prior: no masks given")
    return pos / total


def intensity_prior(lidar: torch.Tensor) -> torch.Tensor:
    """T target from return intensity: I = 1 - inv_intensity (normalised intensity).

    Bright returns come from bare, compacted surfaces (dirt and gravel tracks, dry soil,
    concrete) and dark ones from water, wet ground and shadowed understorey, so brighter reads
    as more traversable. It is a weak, low-weight prior: asphalt is dark and healthy vegetation
    bright at 1064 nm, which is why it is never an anchor.
    """
    return (1.0 - lidar[:, CH["inv_intensity"] : CH["inv_intensity"] + 1]).clamp(0.0, 1.0)


def slope_prior(lidar: torch.Tensor, sigma: float = SLOPE_SIGMA) -> torch.Tensor:
    """exp(-s^2 / (2 sigma^2)) of the slope channel (radians): 1 on the flat, 0.5 near 30 deg."""
    s = lidar[:, CH["slope"] : CH["slope"] + 1]
    return torch.exp(-(s * s) / (2.0 * sigma * sigma))


def height_gradient(lidar: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """|grad h| (m per cell, forward differences) and the mask of cells whose differences use valid cells.

    Only differences between valid cells count, so LiDAR holes do not create cliffs. The mask is
    built from float products (not boolean ops) so the same code exports to ONNX inside the network.
    """
    h = lidar[:, CH["height"] : CH["height"] + 1]
    v = (lidar[:, CH["valid"] : CH["valid"] + 1] > 0.5).to(h.dtype)
    gx = F.pad(h[..., :, 1:] - h[..., :, :-1], (0, 1, 0, 0))
    gy = F.pad(h[..., 1:, :] - h[..., :-1, :], (0, 0, 0, 1))
    vx = F.pad(v[..., :, 1:] * v[..., :, :-1], (0, 1, 0, 0))
    vy = F.pad(v[..., 1:, :] * v[..., :-1, :], (0, 0, 0, 1))
    return torch.sqrt(gx * gx + gy * gy), (v * vx * vy) > 0.5


def height_prior(
    lidar: torch.Tensor,
    sigma: float = HEIGHT_SIGMA,
    quantile: float = HEIGHT_QUANTILE,
    scale: float | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """(prior, mask): prior = exp(-g^2 / (2 sigma^2)) of the normalised height gradient g.

    g = |grad h| / q, clamped to 1. With ``scale`` None, q is the per-sample ``quantile`` over
    masked cells: unit- and resolution-free, "the roughest 5 % of this crop" (the loss's target).
    With ``scale`` (m per cell) q is that constant: the prior of a cell then does not depend on the
    crop or tile around it, which the network's prior needs for tiled inference and ONNX export.
    """
    g, m = height_gradient(lidar)
    if scale is None:
        q = torch.stack([masked_quantile(g[i], m[i], quantile) for i in range(g.shape[0])]).view(-1, 1, 1, 1)
        gn = (g / q.clamp_min(1e-6)).clamp(0.0, 1.0)
    else:
        gn = (g / max(float(scale), 1e-6)).clamp(0.0, 1.0)
    return torch.exp(-(gn * gn) / (2.0 * sigma * sigma)), m


def priors_blend(
    lidar: torch.Tensor, weights: tuple[float, float, float], height_scale: float | None = None
) -> torch.Tensor:
    """(B,1,H,W) in [0, 1]: the intensity, slope and height priors averaged with ``weights``.

    ``weights`` are (intensity, slope, height), the loss's weights of those terms: per cell this
    is the T that minimises the three prior terms alone. Where the height prior is masked (next to
    a LiDAR hole, last row and column) it drops out of the average, as it does from the loss.
    ``height_scale``: see ``height_prior``'s ``scale`` (None: per-sample 95th percentile). The
    one implementation behind the benchmark's ``priors`` row and the network's ``residual_prior``.
    """
    wi, ws, wh = (float(w) for w in weights)
    h_prior, h_mask = height_prior(lidar, scale=height_scale)
    whm = wh * h_mask.to(h_prior.dtype)
    t = wi * intensity_prior(lidar) + ws * slope_prior(lidar) + whm * h_prior
    return t / (wi + ws + whm)


def masked_quantile(x: torch.Tensor, mask: torch.Tensor, q: float) -> torch.Tensor:
    """Linear-interpolation quantile (torch.quantile's default) of x[mask]; 1.0 when empty.

    Built on kthvalue because torch.quantile refuses inputs above 2^24 elements (4096^2 tiles).
    """
    vals = x[mask]
    n = vals.numel()
    if n == 0:
        return torch.ones((), dtype=x.dtype, device=x.device)
    pos = q * (n - 1)
    lo = math.floor(pos)
    hi = min(lo + 1, n - 1)
    v_lo = torch.kthvalue(vals, lo + 1).values
    v_hi = torch.kthvalue(vals, hi + 1).values if hi != lo else v_lo
    return v_lo + (v_hi - v_lo) * (pos - lo)
