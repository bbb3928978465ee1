"""t_param "residual_prior": an untrained network's T is the LiDAR priors' map; the option round-trips."""

from __future__ import annotations

import pytest
import torch

from lightning_trav import InputError
from lightning_trav.losses import LossWeights
from lightning_trav.models.network import build_network, network_from_checkpoint
from lightning_trav.models.options import NetworkOptions
from lightning_trav.models.prior_logit import PRIOR_EPS, PRIOR_HEIGHT_SCALE_M
from lightning_trav.priors import priors_blend
from tests.helpers.trained_like import probe_inputs


def _scene(side: int = 32, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """A tiny terrain-like tile with a LiDAR hole and heights in metres (gradients around the scale)."""
    image, lidar = probe_inputs(side, side, 2, seed=seed)
    lidar[:, 0] *= 150.0  # height: surface-model relief, |grad h| up to several m per cell
    lidar[:, 1] *= 0.8  # slope (rad)
    lidar[:, 7, 5:9, 10:15] = 0.0  # a hole: the height prior drops out next to it
    lidar[:, :3, 5:9, 10:15] = 0.0  # build_lidar_stack writes 0 on invalid cells
    return image, lidar


def _priors(lidar: torch.Tensor) -> torch.Tensor:
    w = LossWeights()
    p = priors_blend(lidar, (w.intensity, w.slope, w.height), height_scale=PRIOR_HEIGHT_SCALE_M)
    return p.clamp(PRIOR_EPS, 1.0 - PRIOR_EPS)


@pytest.mark.parametrize("decoder", ["unet", "bilinear"])
@pytest.mark.parametrize("train_mode", [False, True])
def test_an_untrained_residual_network_returns_the_priors_map(decoder: str, train_mode: bool) -> None:
    torch.manual_seed(0)
    net = build_network(image_scale=2, decoder=decoder, t_param="residual_prior").train(train_mode)
    image, lidar = _scene()
    with torch.no_grad():
        t = net(image, lidar)["traversability"]
    want = _priors(lidar)
    assert float(want.std()) > 0.05  # a map worth comparing, not a constant
    assert torch.allclose(t, want, atol=1e-5, rtol=0.0), float((t - want).abs().max())


def test_the_free_parametrisation_is_the_default_and_starts_elsewhere() -> None:
    assert NetworkOptions().t_param == "free"
    torch.manual_seed(0)
    image, lidar = _scene()
    with torch.no_grad():
        t = build_network(image_scale=2).eval()(image, lidar)["traversability"]
    assert float((t - _priors(lidar)).abs().mean()) > 0.1


def test_the_correction_learns_from_zero() -> None:
    torch.manual_seed(0)
    net = build_network(image_scale=2, t_param="residual_prior")
    image, lidar = _scene()
    out = net(image, lidar)
    (out["traversability"].mean() + out["path_logits"].mean()).backward()
    assert float(net.trav_head.out.weight.grad.abs().sum()) > 0.0  # the zeroed last layer is not stuck


def test_a_bad_t_param_is_an_input_error_naming_the_key() -> None:
    with pytest.raises(InputError, match="t_param"):
        build_network(image_scale=2, t_param="residual")


def test_t_param_round_trips_through_a_checkpoint(tmp_path) -> None:
    import lightning as L

    from lightning_trav.module import TravTask

    torch.manual_seed(0)
    task = TravTask(network={"image_scale": 2, "t_param": "residual_prior"})
    trainer = L.Trainer(logger=False, enable_checkpointing=False, enable_progress_bar=False, accelerator="cpu")
    trainer.strategy.connect(task)
    path = tmp_path / "resid.ckpt"
    trainer.save_checkpoint(path)
    net, hparams = network_from_checkpoint(path)
    assert hparams["network"]["t_param"] == "residual_prior" and net.t_param == "residual_prior"
    image, lidar = _scene(seed=1)
    with torch.no_grad():
        t = net(image, lidar)["traversability"]
    assert torch.allclose(t, _priors(lidar), atol=1e-5, rtol=0.0)
