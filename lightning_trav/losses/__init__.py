"""The composite loss: nnPU corridor learning or MaxEnt inverse RL, regularisers and weak anchors/priors on T.

* ``trav_loss``: ``TravLoss``, the one module returning a dict of named terms (documented there).
* ``options``: ``LossOptions`` (every key, typed), the variant presets ``VARIANTS`` and ``LossWeights``.
* ``terms``: nnPU risk, corridor mass, TV, masked MSE, the alpha_aux ramp.
* ``maxent_irl``: soft value iteration on the planner's grid and the MaxEnt IRL term.
"""

from lightning_trav.losses.maxent_irl import expected_visitation, maxent_irl_nll, maxent_irl_term, soft_values
from lightning_trav.losses.options import (
    OBJECTIVES,
    VARIANTS,
    LossOptions,
    LossWeights,
    WeightOverrides,
    preset_weights,
)
from lightning_trav.losses.terms import alpha_aux, masked_mse, mass_term, nnpu_risk, tv_term
from lightning_trav.losses.trav_loss import AUX_TERMS, TRACK_TARGET, TRAJ_TARGET, TravLoss

__all__ = [
    "AUX_TERMS",
    "OBJECTIVES",
    "TRACK_TARGET",
    "TRAJ_TARGET",
    "VARIANTS",
    "LossOptions",
    "LossWeights",
    "TravLoss",
    "WeightOverrides",
    "alpha_aux",
    "expected_visitation",
    "mass_term",
    "masked_mse",
    "maxent_irl_nll",
    "maxent_irl_term",
    "nnpu_risk",
    "preset_weights",
    "soft_values",
    "tv_term",
]
