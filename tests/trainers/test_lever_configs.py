"""The recipe levers' overlays (docs/results.md, "Levers tried"): each changes only its own keys of default.yaml."""

from __future__ import annotations

import pytest
import torch

from lightning_trav.models.network import build_network
from tests.helpers.trained_like import probe_inputs
from tests.trainers.conftest import merged_config

# overlay -> (network keys, loss keys) it changes on top of default.yaml
LEVERS = {
    "coupled": ({"trav_coupling": True}, {"warmup_epochs": 3.0}),  # the previous default
    "decoupled": ({"trav_coupling": False}, {"warmup_epochs": 3.0}),
}


@pytest.mark.parametrize("lever", sorted(LEVERS))
def test_lever_overlay_changes_only_its_keys(capsys, lever: str) -> None:
    base = merged_config(capsys, "default")["model"]["init_args"]
    cfg = merged_config(capsys, "default", lever)
    model = cfg["model"]["init_args"]
    net, loss = LEVERS[lever]
    assert cfg["trainer"]["default_root_dir"] == f"runs/{lever}"
    assert model["network"] == {**base["network"], **net}
    assert model["network"]["t_param"] == "residual_prior"  # a lever on top of the default's T
    assert model["loss"] == {**base["loss"], **loss}
    assert {k: v for k, v in model.items() if k not in ("network", "loss")} == {
        k: v for k, v in base.items() if k not in ("network", "loss")}


def test_the_default_is_the_measured_lever(capsys) -> None:
    # docs/results.md, "Levers tried": the recipe adopted as the default (decoupled_w0 there)
    model = merged_config(capsys, "default")["model"]["init_args"]
    assert model["network"]["t_param"] == "residual_prior" and model["network"]["trav_coupling"] is False
    assert model["loss"]["warmup_epochs"] == 0


@pytest.mark.parametrize("coupling", [True, False])
def test_without_the_coupling_the_path_logits_send_no_gradient_to_the_residual_t_head(coupling: bool) -> None:
    # What default.yaml's trav_coupling: false claims: nnPU (on the path logits) no longer moves T, whose
    # correction delta then learns from the anchors and priors alone.
    torch.manual_seed(0)
    net = build_network(image_scale=2, t_param="residual_prior", trav_coupling=coupling).train()
    image, lidar = probe_inputs(32, 32, 2, seed=0)
    net(image, lidar)["path_logits"].mean().backward()
    grad = sum(float(p.grad.abs().sum()) for n, p in net.named_parameters()
               if n.startswith("trav_head.") and p.grad is not None)
    assert (grad > 0) is coupling
