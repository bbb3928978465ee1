"""lidar_full_width: a narrower full-resolution LiDAR stream (the training-speed lever), the default unchanged."""

from __future__ import annotations

import pytest
import torch

from lightning_trav import InputError
from lightning_trav.models.network import build_network, network_from_checkpoint
from lightning_trav.models.options import NetworkOptions


def _inputs(h: int = 32, w: int = 32, scale: int = 1):
    g = torch.Generator().manual_seed(0)
    lidar = torch.rand(2, 8, h, w, generator=g)
    lidar[:, 7] = 1.0
    return torch.rand(2, 3, h * scale, w * scale, generator=g), lidar


def test_default_network_is_unchanged():
    # null and feat_channels both build today's network: same parameter names and shapes, no widening conv.
    torch.manual_seed(0)
    default = build_network("small_cnn")
    torch.manual_seed(0)
    same = build_network("small_cnn", lidar_full_width=64)
    assert default.lidar.widen is None and same.lidar.widen is None
    assert {k: v.shape for k, v in default.state_dict().items()} == {k: v.shape for k, v in same.state_dict().items()}
    assert NetworkOptions().lidar_full_width is None


@pytest.mark.parametrize("decoder", ["unet", "bilinear"])
def test_narrow_stream_runs_at_that_width_and_widens_at_the_fusion_grid(decoder):
    torch.manual_seed(0)
    net = build_network("small_cnn", lidar_full_width=16, decoder=decoder).eval()
    image, lidar = _inputs(36, 52)
    full = net.lidar.full_resolution(lidar)
    assert full.shape == (2, 16, 36, 52)  # the full-resolution stages (and the U-Net skip) are 16 wide
    assert net.lidar.pool(full).shape == (2, 64, 9, 13)  # FiLM still modulates feat_channels
    if decoder == "unet":
        assert net.decoder.skip[0].in_channels == 16
    with torch.no_grad():
        out = net(image, lidar)
    assert all(v.shape == (2, 1, 36, 52) and torch.isfinite(v).all() for v in out.values())


def test_narrow_stream_has_fewer_full_resolution_weights():
    # The lever's point: the 3x3 convs at the LiDAR grid shrink with the square of the width.
    wide = build_network("small_cnn").lidar.stage3[0][0].weight.numel()
    narrow = build_network("small_cnn", lidar_full_width=32).lidar.stage3[0][0].weight.numel()
    assert narrow * 4 == wide


def test_narrow_stream_round_trips_through_a_checkpoint(tmp_path):
    torch.manual_seed(0)
    kw = NetworkOptions(lidar_full_width=32).as_kwargs()
    net = build_network(**kw).eval()
    path = tmp_path / "last.ckpt"
    torch.save({"state_dict": {"net." + k: v for k, v in net.state_dict().items()},
                "hyper_parameters": {"network": kw}}, path)
    net2, _ = network_from_checkpoint(path)
    image, lidar = _inputs()
    with torch.no_grad():
        assert torch.equal(net(image, lidar)["path_logits"], net2(image, lidar)["path_logits"])


@pytest.mark.parametrize("bad", [1, 0, 2.5, True, "32"])
def test_bad_width_is_an_input_error_naming_it(bad):
    with pytest.raises(InputError, match="model.network.lidar_full_width"):
        NetworkOptions.from_dict({"lidar_full_width": bad})
