"""The composite loss: non-negative PU corridor learning + regularisers + weak anchors/priors on T.

``TravLoss(variant=..., weights=..., prior=...)(out, batch, epoch) -> dict`` of scalar tensors.

Inputs (all on the LiDAR grid, (B, C, H, W)):

* ``out["path_logits"]`` (B,1,H,W) goal-conditioned path logits z; ``out["traversability"]``
  (B,1,H,W) T in [0, 1] (for ablation E ``path_logits`` is T's logit, see TravNet).
* ``batch["lidar"]`` (B,8,H,W) in ``channels.LIDAR_CHANNELS`` order (height 0, slope 1,
  inv_intensity 2, osm_track 4, valid 7); ``batch["traj_mask"]`` (B,1,H,W) > 0 on the cells of the
  ONE trajectory whose start/goal condition the path head; ``batch["traj_agg"]`` (B,1,H,W) > 0 on
  the cells of any trajectory in the crop (counts are fine). ``start``/``goal`` are not read.
* ``epoch``: float epoch (fractional for a per-step ramp) for alpha_aux.

Terms (unweighted values are returned; ``total`` is the weighted sum):

* ``path`` nnPU (Kiryo et al. 2017) with BCE on z. P = cells within ``corridor_radius`` (5) of
  the trajectory (``priors.corridor_mask``), U = the rest of the crop; pooled over the batch:
  R+_P = mean_P BCE(z, 1), R-_P = mean_P BCE(z, 0), R-_U = mean_U BCE(z, 0),
  Delta = R-_U - pi R-_P, path = pi R+_P + Delta if Delta >= 0 else pi R+_P - Delta.
  (The negative branch makes the step a gradient ascent on Delta, the issue's form of Kiryo's
  "nnPU with gradient ascent", which instead steps on -gamma Delta when Delta < -beta; the
  difference is only the step size gamma=1, beta=0.) ``pu_delta`` reports Delta.
* ``mass`` relative squared error of predicted corridor mass, per sample b:
  ((mean sigmoid(z_b) - mean P_b) / max(mean P_b, pi))^2, averaged over b. The denominator makes
  it scale-free (1 = mass off by a whole corridor); max(., pi) keeps samples without a
  trajectory (P empty) from dividing by zero and still pulls their mass towards 0.
* ``tv`` anisotropic total variation of p = sigmoid(z): mean |p(i,j+1)-p(i,j)| + mean |p(i+1,j)-p(i,j)|.
* ``track`` masked MSE of T to 1.0 on OSM tracks (osm_track > 0.5).
* ``traj`` masked MSE of T to 0.75 on aggregated-trajectory cells (traj_agg > 0).
* ``intensity`` masked MSE of T to I = 1 - inv_intensity on valid cells (see priors.intensity_prior).
* ``slope`` masked MSE of T to exp(-s^2 / (2 * 0.445^2)) on valid cells.
* ``height`` masked MSE of T to exp(-g^2 / (2 * 0.5^2)), g = |grad h| / its 95th percentile,
  clamped to 1, on cells whose differences use valid cells only.
* ``alpha`` = alpha_aux(epoch): track, traj, intensity, slope and height are multiplied by it.

Masked means divide by max(mask count, 1): an empty mask gives 0, never NaN.

Ablation variants (``variant=``): A corridor terms only (path, mass, tv); B A + track/traj
anchors; C A + intensity/slope/height priors; D full loss; E full loss on a single-head
network (build_network(single_head=True)): the corridor terms act on T's logit with the
positives taken from ``traj_agg`` (a goal-agnostic map can only be asked for all trajectories).
``weights={...}`` overrides single weights of the preset (keys of ``LossWeights``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace

import torch
import torch.nn.functional as F
from torch import nn

from lightning_trav.priors import (
    CH,
    HEIGHT_QUANTILE,
    HEIGHT_SIGMA,
    SLOPE_SIGMA,
    corridor_mask,
    height_prior,
    intensity_prior,
    slope_prior,
)

TRACK_TARGET = 1.0
TRAJ_TARGET = 0.75
AUX_TERMS = ("track", "traj", "intensity", "slope", "height")


@dataclass(frozen=True)
class LossWeights:
    """Weights of the loss terms (defaults: the full loss D)."""

    path: float = 1.0
    mass: float = 0.01
    tv: float = 0.02
    track: float = 0.2
    traj: float = 0.1
    intensity: float = 0.05
    slope: float = 0.02
    height: float = 0.02


_FULL = LossWeights()
VARIANTS: dict[str, LossWeights] = {
    "A": replace(_FULL, track=0.0, traj=0.0, intensity=0.0, slope=0.0, height=0.0),
    "B": replace(_FULL, intensity=0.0, slope=0.0, height=0.0),
    "C": replace(_FULL, track=0.0, traj=0.0),
    "D": _FULL,
    "E": _FULL,
}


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


class TravLoss(nn.Module):
    """Composite loss (see the module docstring); returns a dict of named terms and ``total``."""

    def __init__(
        self,
        variant: str = "D",
        weights: dict[str, float] | None = None,
        prior: float | None = None,
        corridor_radius: int = 5,
        warmup_epochs: float = 3.0,
        slope_sigma: float = SLOPE_SIGMA,
        height_sigma: float = HEIGHT_SIGMA,
        height_quantile: float = HEIGHT_QUANTILE,
        prior_momentum: float = 0.99,
    ) -> None:
        super().__init__()
        variant = variant.upper()
        if variant not in VARIANTS:
            raise ValueError(f"loss variant must be one of {sorted(VARIANTS)}, got {variant!r}")
        base = VARIANTS[variant]
        if weights:
            known = {f.name for f in fields(LossWeights)}
            bad = sorted(set(weights) - known)
            if bad:
                raise ValueError(f"unknown loss weight(s) {bad}; known: {sorted(known)}")
            base = replace(base, **{k: float(v) for k, v in weights.items()})
        if prior is not None and not 0.0 < prior < 1.0:
            raise ValueError(f"loss prior (corridor share pi) must be in (0, 1), got {prior}")
        self.variant = variant
        self.weights = base
        self.prior = prior
        self.corridor_radius = int(corridor_radius)
        self.warmup_epochs = float(warmup_epochs)
        self.slope_sigma = slope_sigma
        self.height_sigma = height_sigma
        self.height_quantile = height_quantile
        self.prior_momentum = prior_momentum
        # Running corridor share, used only when no training-set prior was given.
        self.register_buffer("running_prior", torch.tensor(-1.0), persistent=False)

    def set_prior(self, prior: float) -> None:
        """Fix pi (the training-set corridor share from ``priors.estimate_class_prior``)."""
        if not 0.0 < prior < 1.0:
            raise ValueError(f"corridor prior must be in (0, 1), got {prior}")
        self.prior = float(prior)

    def _pi(self, positive: torch.Tensor) -> torch.Tensor:
        """pi: the fixed prior, else a running mean of the batches' corridor share."""
        if self.prior is not None:
            return torch.tensor(self.prior, dtype=torch.float32, device=positive.device)
        batch_pi = positive.float().mean().detach().clamp(1e-4, 0.5)
        if self.training:
            rp = self.running_prior
            new = torch.where(
                rp < 0, batch_pi, self.prior_momentum * rp + (1 - self.prior_momentum) * batch_pi
            )
            self.running_prior.copy_(new)
        return torch.where(self.running_prior < 0, batch_pi, self.running_prior)

    def forward(
        self, out: dict[str, torch.Tensor], batch: dict[str, torch.Tensor], epoch: float = 0.0
    ) -> dict[str, torch.Tensor]:
        """Named terms (unweighted), ``alpha``, ``pu_delta`` and the weighted ``total``."""
        w = self.weights
        z = out["path_logits"].float()
        trav = out["traversability"].float()
        lidar = batch["lidar"].float()
        traj = batch["traj_agg"] if self.variant == "E" else batch["traj_mask"]
        positive = corridor_mask(traj.float(), self.corridor_radius)
        pi = self._pi(positive)

        prob = torch.sigmoid(z)
        path, delta = nnpu_risk(z, positive, pi)
        terms = {"path": path, "mass": mass_term(prob, positive, pi), "tv": tv_term(prob)}

        valid = lidar[:, CH["valid"] : CH["valid"] + 1] > 0.5
        track = lidar[:, CH["osm_track"] : CH["osm_track"] + 1] > 0.5
        agg = batch["traj_agg"].float() > 0
        terms["track"] = masked_mse(trav, torch.full_like(trav, TRACK_TARGET), track)
        terms["traj"] = masked_mse(trav, torch.full_like(trav, TRAJ_TARGET), agg)
        terms["intensity"] = masked_mse(trav, intensity_prior(lidar), valid)
        terms["slope"] = masked_mse(trav, slope_prior(lidar, self.slope_sigma), valid)
        h_prior, h_mask = height_prior(lidar, self.height_sigma, self.height_quantile)
        terms["height"] = masked_mse(trav, h_prior, h_mask)

        alpha = alpha_aux(epoch, self.warmup_epochs)
        wd = asdict(w)
        total = sum(wd[k] * v for k, v in terms.items() if k not in AUX_TERMS)
        total = total + alpha * sum(wd[k] * terms[k] for k in AUX_TERMS)
        terms["alpha"] = torch.tensor(alpha, device=z.device)
        terms["pu_delta"] = delta.detach()
        terms["total"] = total
        return terms
