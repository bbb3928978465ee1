"""The loss's elementwise terms: the alpha_aux ramp, masked MSE, nnPU risk, corridor mass and TV."""

from __future__ import annotations

import torch
import torch.nn.functional as F


def alpha_aux(epoch: float, warmup_epochs: float = 3.0) -> float:
    """Linear ramp of the anchor/prior terms: 0 at epoch 0, 1 from ``warmup_epochs`` on."""
    if warmup_epochs <= 0:
        return 1.0
    return float(min(max(epoch / warmup_epochs, 0.0), 1.0))


def masked_mse(x: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """sum(mask * (x - target)^2) / max(sum(mask), 1)."""
    m = mask.to(x.dtype)
    return (m * (x - target) ** 2).sum() / m.sum().clamp_min(1.0)


def nnpu_risk(
    logits: torch.Tensor, positive: torch.Tensor, prior: torch.Tensor | float
) -> tuple[torch.Tensor, torch.Tensor]:
    """(nnPU loss, Delta) for BCE on logits; ``positive`` {0,1}, the rest is unlabeled."""
    p = positive.to(logits.dtype)
    u = 1.0 - p
    bce_pos = F.softplus(-logits)  # BCE(z, 1)
    bce_neg = F.softplus(logits)  # BCE(z, 0)
    n_p = p.sum().clamp_min(1.0)
    n_u = u.sum().clamp_min(1.0)
    r_p_plus = (p * bce_pos).sum() / n_p
    r_p_minus = (p * bce_neg).sum() / n_p
    r_u_minus = (u * bce_neg).sum() / n_u
    delta = r_u_minus - prior * r_p_minus
    loss = prior * r_p_plus + torch.where(delta < 0, -delta, delta)
    return loss, delta


def mass_term(
    prob: torch.Tensor, positive: torch.Tensor, prior: torch.Tensor | float
) -> torch.Tensor:
    """Mean over samples of ((mean prob - mean P) / max(mean P, prior))^2."""
    m = prob.flatten(1).mean(1)
    c = positive.to(prob.dtype).flatten(1).mean(1)
    denom = torch.maximum(c, torch.as_tensor(prior, dtype=prob.dtype, device=prob.device))
    return (((m - c) / denom.clamp_min(1e-8)) ** 2).mean()


def tv_term(prob: torch.Tensor) -> torch.Tensor:
    """Anisotropic total variation: mean |horizontal diff| + mean |vertical diff|."""
    return (prob[..., :, 1:] - prob[..., :, :-1]).abs().mean() + (
        prob[..., 1:, :] - prob[..., :-1, :]
    ).abs().mean()
