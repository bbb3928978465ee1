"""TravLoss: the composite loss, one module returning a dict of named terms and their weighted ``total``.

``TravLoss(LossOptions(...))(out, batch, epoch) -> dict`` of scalar tensors (keyword options work
too: ``TravLoss(variant="A", weights={"tv": 0.5})``).

Inputs (all on the LiDAR grid, (B, C, H, W)):

* ``out["path_logits"]`` (B,1,H,W) goal-conditioned path logits z; ``out["traversability"]``
  (B,1,H,W) T in [0, 1] (for ablation E ``path_logits`` is T's logit, see TravNet).
* ``batch["lidar"]`` (B,8,H,W) in ``channels.LIDAR_CHANNELS`` order (height 0, slope 1,
  inv_intensity 2, osm_track 4, valid 7); ``batch["traj_mask"]`` (B,1,H,W) > 0 on the cells of the
  ONE trajectory whose start/goal condition the path head; ``batch["traj_agg"]`` (B,1,H,W) > 0 on
  the cells of any trajectory in the crop (counts are fine). ``start``/``goal`` (B,1,H,W) heatmaps
  peaked at that trajectory's ends are read by the IRL term only.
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
* ``irl`` (objective ``maxent_irl`` only) MaxEnt inverse RL on T: -log P(the soft-optimal route
  from the trajectory's start to its goal, on the planner's cost 1 - T, stays within
  ``irl_corridor_radius`` of it), in nats per trajectory cell (``losses.maxent_irl``).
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
``objective="maxent_irl"`` keeps the variant's anchors/priors and replaces path/mass/tv (weight
0) by ``irl`` (weight 1); ``weights`` overrides single weights of the preset (``WeightOverrides``).
"""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

import torch
from torch import nn

from lightning_trav.losses.maxent_irl import maxent_irl_term
from lightning_trav.losses.options import LossOptions
from lightning_trav.losses.terms import alpha_aux, masked_mse, mass_term, nnpu_risk, tv_term
from lightning_trav.priors import CH, corridor_mask, height_prior, intensity_prior, slope_prior

TRACK_TARGET = 1.0
TRAJ_TARGET = 0.75
AUX_TERMS = ("track", "traj", "intensity", "slope", "height")


class TravLoss(nn.Module):
    """Composite loss (see the module docstring); returns a dict of named terms and ``total``."""

    def __init__(self, options: LossOptions | dict[str, Any] | None = None, **overrides: Any) -> None:
        """Loss from ``options`` (``LossOptions``, or a dict of its keys), with keyword ``overrides`` on top."""
        super().__init__()
        opts = LossOptions.from_value(options)
        if overrides:
            opts = LossOptions.from_value({**opts.to_dict(), **overrides})
        self.options = opts
        self.variant = opts.variant
        self.objective = opts.objective
        self.weights = opts.resolved_weights
        self.prior = opts.prior
        self.corridor_radius = int(opts.corridor_radius)
        self.warmup_epochs = float(opts.warmup_epochs)
        # Running corridor share, used only when no training-set prior was given.
        self.register_buffer("running_prior", torch.tensor(-1.0), persistent=False)

    def set_prior(self, prior: float) -> None:
        """Fix pi (the training-set corridor share from ``priors.estimate_class_prior``)."""
        if not 0.0 < prior < 1.0:
            raise ValueError(f"corridor prior must be in (0, 1), got {prior}")
        self.prior = float(prior)

    def _pi(self, positive: torch.Tensor) -> torch.Tensor:
        """Pi: the fixed prior, else a running mean of the batches' corridor share."""
        if self.prior is not None:
            return torch.tensor(self.prior, dtype=torch.float32, device=positive.device)
        batch_pi = positive.float().mean().detach().clamp(1e-4, 0.5)
        if self.training:
            rp = self.running_prior
            m = self.options.prior_momentum
            self.running_prior.copy_(torch.where(rp < 0, batch_pi, m * rp + (1 - m) * batch_pi))
        return torch.where(self.running_prior < 0, batch_pi, self.running_prior)

    def forward(
        self, out: dict[str, torch.Tensor], batch: dict[str, torch.Tensor], epoch: float = 0.0
    ) -> dict[str, torch.Tensor]:
        """Named terms (unweighted), ``alpha``, ``pu_delta`` and the weighted ``total``."""
        o, w = self.options, self.weights
        z = out["path_logits"].float()
        trav = out["traversability"].float()
        lidar = batch["lidar"].float()
        traj = batch["traj_agg"] if self.variant == "E" else batch["traj_mask"]
        positive = corridor_mask(traj.float(), self.corridor_radius)
        pi = self._pi(positive)

        prob = torch.sigmoid(z)
        path, delta = nnpu_risk(z, positive, pi)
        terms = {"path": path, "mass": mass_term(prob, positive, pi), "tv": tv_term(prob)}
        if w.irl:  # the only costly term: computed when it counts
            terms["irl"] = maxent_irl_term(
                trav, batch, beta=o.irl_beta, length_weight=o.irl_length_weight,
                corridor_radius=o.irl_corridor_radius, iterations=o.irl_iterations,
            )

        valid = lidar[:, CH["valid"] : CH["valid"] + 1] > 0.5
        track = lidar[:, CH["osm_track"] : CH["osm_track"] + 1] > 0.5
        agg = batch["traj_agg"].float() > 0
        terms["track"] = masked_mse(trav, torch.full_like(trav, TRACK_TARGET), track)
        terms["traj"] = masked_mse(trav, torch.full_like(trav, TRAJ_TARGET), agg)
        terms["intensity"] = masked_mse(trav, intensity_prior(lidar), valid)
        terms["slope"] = masked_mse(trav, slope_prior(lidar, o.slope_sigma), valid)
        h_prior, h_mask = height_prior(lidar, o.height_sigma, o.height_quantile)
        terms["height"] = masked_mse(trav, h_prior, h_mask)

        alpha = alpha_aux(epoch, self.warmup_epochs)
        wd = asdict(w)
        total = sum(wd[k] * v for k, v in terms.items() if k not in AUX_TERMS)
        total = total + alpha * sum(wd[k] * terms[k] for k in AUX_TERMS)
        terms["alpha"] = torch.tensor(alpha, device=z.device)
        terms["pu_delta"] = delta.detach()
        terms["total"] = total
        return terms
