"""TravLoss terms against hand computations, the alpha_aux ramp, variants and corridor helpers."""

from __future__ import annotations

import math

import pytest
import torch

from lightning_trav.losses import (
    VARIANTS,
    LossWeights,
    TravLoss,
    alpha_aux,
    mass_term,
    nnpu_risk,
    tv_term,
)
from lightning_trav.priors import (
    corridor_mask,
    estimate_class_prior,
    height_prior,
    masked_quantile,
    slope_prior,
)


def sp(x: float) -> float:
    """Softplus."""
    return math.log1p(math.exp(x))


@pytest.mark.parametrize("epoch,expected", [(0, 0.0), (1.5, 0.5), (3, 1.0), (10, 1.0), (-1, 0.0)])
def test_alpha_aux_ramp(epoch, expected):
    assert alpha_aux(epoch) == pytest.approx(expected)


def test_alpha_aux_custom_and_no_warmup():
    assert alpha_aux(1.0, warmup_epochs=4) == pytest.approx(0.25)
    assert alpha_aux(0.0, warmup_epochs=0) == 1.0


@pytest.mark.parametrize("r,count", [(0, 1), (1, 5), (2, 13), (5, 81)])
def test_corridor_mask_is_a_disk(r, count):
    m = torch.zeros(1, 1, 15, 15)
    m[0, 0, 7, 7] = 3.0  # counts are fine
    c = corridor_mask(m, r)
    assert int(c.sum()) == count
    if r == 5:
        assert (
            c[0, 0, 7, 12] == 1
            and c[0, 0, 7, 13] == 0
            and c[0, 0, 3, 4] == 1
            and c[0, 0, 3, 3] == 0
        )


def test_estimate_class_prior():
    a = torch.zeros(20, 20)
    a[10, 10] = 1
    b = torch.zeros(1, 20, 20).numpy()
    assert estimate_class_prior([a, b], radius=5) == pytest.approx(81 / 800)


def test_nnpu_positive_delta_by_hand():
    z = torch.tensor([[[[0.0, 1.0], [-1.0, 2.0]]]])
    p = torch.tensor([[[[1.0, 0.0], [0.0, 0.0]]]])
    loss, delta = nnpu_risk(z, p, 0.25)
    r_p_plus, r_p_minus = sp(-0.0), sp(0.0)
    r_u_minus = (sp(1.0) + sp(-1.0) + sp(2.0)) / 3
    d = r_u_minus - 0.25 * r_p_minus
    assert d > 0
    assert float(delta) == pytest.approx(d, rel=1e-6)
    assert float(loss) == pytest.approx(0.25 * r_p_plus + d, rel=1e-6)


def test_nnpu_negative_delta_ascends_on_delta():
    z = torch.tensor([[[[4.0, 4.0], [-5.0, -5.0]]]], requires_grad=True)
    p = torch.tensor([[[[1.0, 1.0], [0.0, 0.0]]]])
    loss, delta = nnpu_risk(z, p, 0.5)
    d = sp(-5.0) - 0.5 * sp(4.0)
    assert d < 0 and float(delta.detach()) == pytest.approx(d, rel=1e-6)
    assert float(loss.detach()) == pytest.approx(0.5 * sp(-4.0) - d, rel=1e-6)
    loss.backward()
    # -Delta is minimised: the unlabeled logits are pushed UP (gradient ascent on Delta).
    assert (z.grad[0, 0, 1] < 0).all()


def test_nnpu_without_positives_is_mean_negative_bce():
    z = torch.tensor([[[[0.5, -0.5]]]])
    loss, _ = nnpu_risk(z, torch.zeros_like(z), 0.1)
    assert float(loss) == pytest.approx((sp(0.5) + sp(-0.5)) / 2, rel=1e-6)


def test_mass_term_by_hand():
    prob = torch.tensor([[[[0.5, 0.5], [0.0, 0.0]]], [[[0.2, 0.2], [0.2, 0.2]]]])
    pos = torch.tensor([[[[1.0, 0.0], [0.0, 0.0]]], [[[0.0, 0.0], [0.0, 0.0]]]])
    # sample 0: mass 0.25, share 0.25 -> 0; sample 1: mass 0.2, share 0 -> ((0.2 - 0) / pi)^2
    assert float(mass_term(prob, pos, 0.1)) == pytest.approx((0.0 + (0.2 / 0.1) ** 2) / 2, rel=1e-5)


def test_tv_term_by_hand():
    prob = torch.tensor([[[[0.0, 1.0], [0.5, 0.5]]]])
    # horizontal |1-0|, |0.5-0.5| -> mean 0.5 ; vertical |0.5-0|, |0.5-1| -> mean 0.5
    assert float(tv_term(prob)) == pytest.approx(1.0)


def test_slope_prior_crosses_half_near_30_degrees():
    s = torch.zeros(1, 8, 1, 3)
    s[0, 1, 0] = torch.tensor([0.0, math.radians(30), 0.445])
    v = slope_prior(s)[0, 0, 0]
    assert float(v[0]) == 1.0
    assert float(v[1]) == pytest.approx(0.5, abs=0.005)
    assert float(v[2]) == pytest.approx(math.exp(-0.5), rel=1e-6)


def test_masked_quantile_matches_torch_quantile():
    x = torch.rand(50, generator=torch.Generator().manual_seed(0))
    m = x > 0.2
    assert float(masked_quantile(x, m, 0.95)) == pytest.approx(
        float(torch.quantile(x[m], 0.95)), rel=1e-6
    )
    assert float(masked_quantile(x, torch.zeros_like(m), 0.95)) == 1.0


def test_height_prior_by_hand():
    lidar = torch.zeros(1, 8, 3, 3)
    lidar[0, 0] = torch.tensor([[0.0, 1.0, 3.0]] * 3)  # gx = 1, 2 ; gy = 0
    lidar[0, 7] = 1.0
    prior, mask = height_prior(lidar)
    # differences need both cells: last row and column drop out -> 4 cells, g = [1, 2, 1, 2]
    assert mask[0, 0].tolist() == [[True, True, False]] * 2 + [[False, False, False]]
    # q95 of [1, 1, 2, 2] = 2 -> g/q = 0.5, 1 -> exp(-x^2 / (2 * 0.5^2))
    assert float(prior[0, 0, 0, 0]) == pytest.approx(math.exp(-0.5), rel=1e-6)
    assert float(prior[0, 0, 1, 1]) == pytest.approx(math.exp(-2.0), rel=1e-6)
    lidar[0, 7, 0, 0] = 0.0  # an invalid cell removes itself and its left/up neighbours' diffs
    _, mask = height_prior(lidar)
    assert mask[0, 0].tolist() == [[False, True, False], [True, True, False], [False, False, False]]


def _batch(t: float = 0.5, path_logit: float = 0.0):
    """2x2 crop, hand-checkable: track at (0,0), trajectory at (0,1), slope 0.445 at (1,0)."""
    lidar = torch.zeros(1, 8, 2, 2)
    lidar[0, 1, 1, 0] = 0.445
    lidar[0, 2] = torch.tensor([[0.2, 0.4], [0.6, 0.8]])  # inv_intensity
    lidar[0, 4, 0, 0] = 1.0
    lidar[0, 7] = 1.0
    traj = torch.zeros(1, 1, 2, 2)
    traj[0, 0, 0, 1] = 1.0
    out = {
        "traversability": torch.full((1, 1, 2, 2), t),
        "path_logits": torch.full((1, 1, 2, 2), path_logit),
    }
    return out, {"lidar": lidar, "traj_mask": traj, "traj_agg": traj.clone()}


def test_anchor_and_prior_terms_by_hand():
    out, batch = _batch(t=0.5)
    terms = TravLoss(prior=0.25, corridor_radius=0)(out, batch, epoch=10)
    assert float(terms["track"]) == pytest.approx((0.5 - 1.0) ** 2)
    assert float(terms["traj"]) == pytest.approx((0.5 - 0.75) ** 2)
    intensity = [0.8, 0.6, 0.4, 0.2]
    assert float(terms["intensity"]) == pytest.approx(sum((0.5 - i) ** 2 for i in intensity) / 4)
    slope = [1.0, 1.0, math.exp(-0.5), 1.0]
    assert float(terms["slope"]) == pytest.approx(sum((0.5 - s) ** 2 for s in slope) / 4, rel=1e-6)
    # flat height: one cell with both differences (0,0): g = 0, q clamped -> prior 1
    assert float(terms["height"]) == pytest.approx(0.25)
    # corridor terms with z = 0: p = 0.5; P = {(0,1)}, pi = 0.25
    d = sp(0.0) - 0.25 * sp(0.0)
    assert float(terms["path"]) == pytest.approx(0.25 * sp(0.0) + d, rel=1e-6)
    assert float(terms["mass"]) == pytest.approx(((0.5 - 0.25) / 0.25) ** 2)
    assert float(terms["tv"]) == 0.0


@pytest.mark.parametrize("variant", ["A", "B", "C", "D", "E"])
@pytest.mark.parametrize("epoch", [0.0, 1.5, 10.0])
def test_total_is_the_weighted_sum_for_each_variant(variant, epoch):
    out, batch = _batch(t=0.3, path_logit=-0.7)
    terms = TravLoss(variant=variant, prior=0.2, corridor_radius=0)(out, batch, epoch=epoch)
    w = VARIANTS[variant]
    a = alpha_aux(epoch)
    expected = (
        w.path * terms["path"]
        + w.mass * terms["mass"]
        + w.tv * terms["tv"]
        + a
        * (
            w.track * terms["track"]
            + w.traj * terms["traj"]
            + w.intensity * terms["intensity"]
            + w.slope * terms["slope"]
            + w.height * terms["height"]
        )
    )
    assert float(terms["total"]) == pytest.approx(float(expected), rel=1e-6)
    assert float(terms["alpha"]) == pytest.approx(a)


def test_variant_presets():
    full = LossWeights()
    assert (full.path, full.mass, full.tv, full.track, full.traj) == (1.0, 0.01, 0.02, 0.2, 0.1)
    assert (full.intensity, full.slope, full.height) == (0.05, 0.02, 0.02)
    assert VARIANTS["A"].track == VARIANTS["A"].slope == VARIANTS["A"].intensity == 0.0
    assert VARIANTS["B"].track == 0.2 and VARIANTS["B"].slope == 0.0
    assert VARIANTS["C"].track == 0.0 and VARIANTS["C"].height == 0.02
    assert VARIANTS["D"] == VARIANTS["E"] == full


def test_variant_e_uses_the_aggregate_trajectories():
    out, batch = _batch(path_logit=0.3)
    batch["traj_mask"] = torch.zeros_like(batch["traj_mask"])
    d = TravLoss(variant="D", prior=0.25, corridor_radius=0)(out, batch, epoch=0)
    e = TravLoss(variant="E", prior=0.25, corridor_radius=0)(out, batch, epoch=0)
    assert float(d["path"]) == pytest.approx(sp(0.3))  # no positives: all unlabeled
    assert float(e["path"]) != pytest.approx(float(d["path"]))


def test_weight_overrides_and_bad_config():
    loss = TravLoss(variant="a", weights={"tv": 0.5})
    assert loss.weights.tv == 0.5 and loss.weights.track == 0.0 and loss.variant == "A"
    with pytest.raises(ValueError, match="unknown loss weight"):
        TravLoss(weights={"smoothness": 1.0})
    with pytest.raises(ValueError, match="variant must be one of"):
        TravLoss(variant="F")
    with pytest.raises(ValueError, match="in \\(0, 1\\)"):
        TravLoss(prior=1.5)


def test_running_prior_when_none_given():
    out, batch = _batch()
    loss = TravLoss(corridor_radius=0).train()
    loss(out, batch)
    assert float(loss.running_prior) == pytest.approx(0.25)
    loss.set_prior(0.1)
    assert loss._pi(torch.zeros(1)).item() == pytest.approx(0.1)


def test_gradients_and_no_nan_on_empty_masks():
    z = torch.zeros(2, 1, 8, 8, requires_grad=True)
    t = torch.full((2, 1, 8, 8), 0.5, requires_grad=True)
    batch = {
        "lidar": torch.zeros(2, 8, 8, 8),
        "traj_mask": torch.zeros(2, 1, 8, 8),
        "traj_agg": torch.zeros(2, 1, 8, 8),
    }
    terms = TravLoss(prior=0.1)({"traversability": t, "path_logits": z}, batch, epoch=5)
    assert all(torch.isfinite(v) for v in terms.values())
    terms["total"].backward()
    assert torch.isfinite(z.grad).all() and z.grad.abs().sum() > 0
