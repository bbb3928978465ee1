"""TravNet: shapes, goal-agnostic T, gradient routing, feature caching, DINOv3 path, checkpoints."""

from __future__ import annotations

import pytest
import torch

from lightning_trav import InputError
from lightning_trav.data.training.heatmaps import gaussian_heatmap
from lightning_trav.models.network import build_network, network_from_checkpoint
from tests.models.dino_checkpoints import TINY, save_timm_safetensors, tiny_dinov3

TINY_ENC = dict(TINY, fpn_width=16)


def _inputs(b: int, h: int, w: int, scale: int = 1, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    image = torch.rand(b, 3, h * scale, w * scale, generator=g)
    lidar = torch.rand(b, 8, h, w, generator=g)
    lidar[:, 7] = 1.0
    return image, lidar


def _heat(b: int, h: int, w: int, cell) -> torch.Tensor:
    return torch.from_numpy(gaussian_heatmap((h, w), cell)).expand(b, 1, h, w).clone()


@pytest.fixture(scope="module")
def net():
    torch.manual_seed(0)
    return build_network("small_cnn").eval()


@pytest.fixture(scope="module", params=["bilinear", "unet"])
def trained_like_net(request):
    """The small CNN with trained-like weights: imagery and LiDAR both move T (untrained, FiLM is 0)."""
    from tests.helpers.trained_like import spread_weights

    torch.manual_seed(0)
    return spread_weights(build_network("small_cnn", decoder=request.param), seed=3)


# 36 x 52 and 28 x 12 are multiples of the fusion stride 4 but not of 8: no 2x-pyramid shortcut.
@pytest.mark.parametrize("decoder", ["bilinear", "unet"])
@pytest.mark.parametrize("h,w,scale", [(32, 32, 1), (36, 52, 1), (20, 44, 2), (28, 12, 3)])
def test_output_shapes(h, w, scale, decoder):
    torch.manual_seed(0)
    net = build_network("small_cnn", image_scale=scale, decoder=decoder).eval()
    image, lidar = _inputs(2, h, w, scale)
    with torch.no_grad():
        out = net(image, lidar, _heat(2, h, w, (3, 4)), _heat(2, h, w, (h - 3, w - 5)))
    assert set(out) == {"traversability", "path_logits"}
    for v in out.values():
        assert v.shape == (2, 1, h, w) and torch.isfinite(v).all()
    t = out["traversability"]
    assert float(t.min()) >= 0.0 and float(t.max()) <= 1.0


def test_unet_heads_run_at_the_lidar_grid():
    # The bilinear decoder's heads see the fusion grid (h/4); the U-Net's see the LiDAR grid itself.
    seen = {}
    for decoder in ("bilinear", "unet"):
        torch.manual_seed(0)
        net = build_network("small_cnn", decoder=decoder).eval()
        hooks = [getattr(net, h).out.register_forward_hook(
            lambda _m, _i, out, k=(decoder, h): seen.__setitem__(k, tuple(out.shape[-2:])))
            for h in ("trav_head", "path_head")]
        image, lidar = _inputs(1, 36, 52)
        with torch.no_grad():
            net(image, lidar, _heat(1, 36, 52, (3, 4)), _heat(1, 36, 52, (30, 40)))
        for hook in hooks:
            hook.remove()
    assert seen == {("bilinear", "trav_head"): (9, 13), ("bilinear", "path_head"): (9, 13),
                    ("unet", "trav_head"): (36, 52), ("unet", "path_head"): (36, 52)}


def test_unet_skip_carries_the_cells_own_lidar():
    # The cell's own LiDAR reaches the U-Net's T through the full-resolution skip, not only
    # through the pooled fusion grid: cutting the skip changes that gradient.
    from tests.helpers.trained_like import spread_weights

    torch.manual_seed(0)
    net = spread_weights(build_network("small_cnn", decoder="unet"), seed=1)
    image, lidar = _inputs(1, 32, 32)
    lidar.requires_grad_(True)
    t = net(image, lidar)["traversability"]
    (grad,) = torch.autograd.grad(t[0, 0, 13, 17], lidar)
    assert float(grad[0, :, 13, 17].abs().sum()) > 0.0
    with torch.no_grad():
        net.decoder.skip[0].weight.zero_()  # cut the skip: the cell's own LiDAR reaches T only via F
    (cut,) = torch.autograd.grad(net(image, lidar)["traversability"][0, 0, 13, 17], lidar)
    assert float((grad - cut).abs().sum()) > 0.0


def test_small_cnn_size_and_attributes(net):
    n_img = sum(p.numel() for p in net.image_encoder.parameters())
    assert 100_000 <= n_img <= 300_000
    assert net.image_encoder_frozen is False
    assert net.fixed_tile is None and net.image_scale == 1 and net.size_multiple == 4
    assert net.image_mean.shape == (1, 3, 1, 1) and net.image_std.shape == (1, 3, 1, 1)
    assert net.encoder_id.startswith("small_cnn")


def test_traversability_is_goal_agnostic(trained_like_net):
    # On a network whose imagery branch is live: a leak of start/goal into T through FiLM or the
    # imagery features would show here (on an untrained one FiLM's output is 0 and hides it).
    net = trained_like_net
    image, lidar = _inputs(1, 32, 48)
    with torch.no_grad():
        a = net(image, lidar, _heat(1, 32, 48, (2, 2)), _heat(1, 32, 48, (30, 45)))
        b = net(image, lidar, _heat(1, 32, 48, (16, 30)), _heat(1, 32, 48, (5, 7)))
        c = net(image, lidar, None, None)
        other_image = net(image.flip(1), lidar)["traversability"]
    assert torch.equal(a["traversability"], b["traversability"])
    assert torch.equal(a["traversability"], c["traversability"])
    assert not torch.allclose(a["path_logits"], b["path_logits"])
    assert float((other_image - c["traversability"]).abs().mean()) > 0.02  # the imagery does reach T


def test_none_and_empty_heatmaps_are_the_same(net):
    image, lidar = _inputs(2, 32, 32)
    z = torch.zeros(2, 1, 32, 32)
    with torch.no_grad():
        a = net(image, lidar)
        b = net(image, lidar, z, z)
    assert torch.equal(a["path_logits"], b["path_logits"])


def _grads(net) -> dict[str, bool]:
    return {
        n: p.grad is not None and bool(p.grad.abs().sum() > 0) for n, p in net.named_parameters()
    }


@pytest.mark.parametrize("decoder", ["bilinear", "unet"])
def test_gradients_flow_only_where_expected(decoder):
    torch.manual_seed(0)
    net = build_network("small_cnn", trav_coupling=False, decoder=decoder).train()
    # FiLM's output conv starts at zero (identity fusion); after any step it is not.
    torch.nn.init.normal_(net.film.out.weight, std=0.01)
    image, lidar = _inputs(2, 32, 32)
    start, goal = _heat(2, 32, 32, (4, 4)), _heat(2, 32, 32, (28, 26))
    net(image, lidar, start, goal)["traversability"].mean().backward()
    g = _grads(net)
    assert not any(v for n, v in g.items() if n.startswith(("goal_encoder.", "path_head.")))
    assert any(v for n, v in g.items() if n.startswith("trav_head."))
    assert any(v for n, v in g.items() if n.startswith("lidar."))
    assert any(v for n, v in g.items() if n.startswith("image_encoder."))
    net.zero_grad(set_to_none=True)
    net(image, lidar, start, goal)["path_logits"].mean().backward()
    g = _grads(net)
    for prefix in ("goal_encoder.", "path_head.", "lidar.", "image_encoder."):
        assert any(v for n, v in g.items() if n.startswith(prefix)), prefix
    # uncoupled, the heads share only F: the path logits never reach the traversability head
    assert not any(v for n, v in g.items() if n.startswith("trav_head."))
    coupled = build_network("small_cnn", decoder=decoder).train()
    coupled(image, lidar, start, goal)["path_logits"].mean().backward()
    assert any(v for n, v in _grads(coupled).items() if n.startswith("trav_head."))


def test_single_head_has_no_goal_path():
    torch.manual_seed(0)
    net = build_network("small_cnn", single_head=True).eval()
    assert not hasattr(net, "goal_encoder") and not hasattr(net, "path_head")
    image, lidar = _inputs(1, 32, 32)
    with torch.no_grad():
        a = net(image, lidar, _heat(1, 32, 32, (1, 1)), _heat(1, 32, 32, (30, 30)))
        b = net(image, lidar)
    assert torch.equal(a["path_logits"], b["path_logits"])
    torch.testing.assert_close(torch.sigmoid(a["path_logits"]), a["traversability"])


def test_precomputed_image_features_give_the_same_output(net):
    image, lidar = _inputs(2, 32, 40)
    with torch.no_grad():
        feats = net.encode_image(image)
        a = net(image, lidar)
        b = net(None, lidar, image_feats=feats)
    for k in a:
        assert torch.equal(a[k], b[k])


def test_wrong_input_shapes_are_explained(net):
    image, lidar = _inputs(1, 32, 32)
    with pytest.raises(ValueError, match="image must be"):
        net(image[..., :16], lidar)
    with pytest.raises(ValueError, match="multiples of 4"):
        net(image[..., :30, :30], lidar[..., :30, :30])
    with pytest.raises(ValueError, match="lidar must be"):
        net(image, lidar[:, :5])


def test_small_cnn_refuses_a_weights_file():
    with pytest.raises(InputError, match="small_cnn trains from scratch"):
        build_network("small_cnn", weights="x.pth")


def test_unknown_encoder_is_input_error():
    with pytest.raises(InputError, match="unknown encoder 'resnet'"):
        build_network("resnet")


@pytest.fixture(scope="module")
def dino_weights(tmp_path_factory):
    return save_timm_safetensors(
        tiny_dinov3(), tmp_path_factory.mktemp("dino") / "tiny.safetensors"
    )


def _dino_net(weights, **kw):
    torch.manual_seed(0)
    return build_network(
        "dinov3_vits16", weights=str(weights), encoder_kwargs=TINY_ENC, tile=64, **kw
    )


def test_dinov3_network_forward_and_frozen_backbone(dino_weights):
    net = _dino_net(dino_weights).train()
    assert net.image_encoder_frozen and net.fixed_tile == 64 and net.size_multiple == 16
    assert "dinov3_vits16" in net.encoder_id and len(net.encoder_id.rsplit("-", 1)[1]) == 16
    assert not net.image_encoder.backbone.training  # eval kept under train()
    assert all(not p.requires_grad for p in net.image_encoder.backbone.parameters())
    image, lidar = _inputs(1, 32, 48)
    out = net(image, lidar, _heat(1, 32, 48, (2, 3)), _heat(1, 32, 48, (30, 40)))
    assert out["traversability"].shape == (1, 1, 32, 48)
    (out["traversability"].mean() + out["path_logits"].mean()).backward()
    assert all(p.grad is None for p in net.image_encoder.backbone.parameters())
    assert any(p.grad is not None for p in net.image_encoder.fpn.parameters())
    feats = net.encode_image(image)
    assert feats.shape == (1, 4 * 32, 2, 3) and not feats.requires_grad


def test_dinov3_sat_normalisation():
    from lightning_trav.models.dinov3 import SAT_MEAN, SAT_STD
    from lightning_trav.models.image_encoders import DINOv3Encoder

    enc = DINOv3Encoder("dinov3_vitl16_sat", require_weights=False, **dict(TINY, fpn_width=16))
    torch.testing.assert_close(enc.mean.flatten(), torch.tensor(SAT_MEAN))
    torch.testing.assert_close(enc.std.flatten(), torch.tensor(SAT_STD))


def test_dinov3_network_needs_its_weights(tmp_path):
    with pytest.raises(InputError, match="needs a local weights file"):
        build_network("dinov3_vitl16_sat")
    with pytest.raises(InputError, match="absent.pth: DINOv3 weights file not found"):
        build_network("dinov3_vitl16_sat", weights=str(tmp_path / "absent.pth"))


def _save_ckpt(path, net, network_kwargs, **extra_hparams):
    torch.save(
        {
            "state_dict": {"net." + k: v for k, v in net.state_dict().items()},
            "hyper_parameters": {"network": network_kwargs, **extra_hparams},
            "epoch": 1,
        },
        path,
    )
    return path


def test_network_from_checkpoint_round_trip(tmp_path, net):
    kw = {"image_encoder": "small_cnn", "fusion_stride": 4}
    path = _save_ckpt(tmp_path / "last.ckpt", net, kw, lr=1e-3)
    net2, hp = network_from_checkpoint(path)
    assert hp["network"] == kw and hp["lr"] == 1e-3 and not net2.training
    image, lidar = _inputs(1, 32, 32)
    with torch.no_grad():
        assert torch.equal(net(image, lidar)["path_logits"], net2(image, lidar)["path_logits"])


@pytest.mark.parametrize("coupling", [True, False])
def test_checkpoint_without_the_coupling_and_decoder_keys_loads_as_saved(tmp_path, coupling):
    torch.manual_seed(0)
    # Checkpoints from before the decoder option hold the bilinear network.
    saved = build_network("small_cnn", trav_coupling=coupling, decoder="bilinear").eval()
    path = _save_ckpt(tmp_path / "c.ckpt", saved, {"image_encoder": "small_cnn"})
    net2, _ = network_from_checkpoint(path)  # the state dict says whether it was coupled
    assert net2.trav_coupling is coupling and net2.decoder_name == "bilinear"
    image, lidar = _inputs(1, 32, 32)
    start, goal = _heat(1, 32, 32, (4, 4)), _heat(1, 32, 32, (28, 26))
    with torch.no_grad():
        assert torch.equal(
            saved(image, lidar, start, goal)["path_logits"],
            net2(image, lidar, start, goal)["path_logits"],
        )


def test_network_from_checkpoint_dinov3_without_weights_file(tmp_path, dino_weights):
    net = _dino_net(dino_weights).eval()
    kw = {
        "image_encoder": "dinov3_vits16",
        "weights": str(tmp_path / "gone.safetensors"),
        "encoder_kwargs": TINY_ENC,
        "tile": 64,
    }
    net2, _ = network_from_checkpoint(_save_ckpt(tmp_path / "d.ckpt", net, kw))
    image, lidar = _inputs(1, 32, 32)
    with torch.no_grad():
        assert torch.equal(
            net(image, lidar)["traversability"], net2(image, lidar)["traversability"]
        )


def test_network_from_checkpoint_incompatible_config(tmp_path, net):
    path = _save_ckpt(tmp_path / "a.ckpt", net, {"image_encoder": "small_cnn", "feat_channels": 32})
    with pytest.raises(
        InputError, match="a.ckpt: checkpoint does not match its network config.*shape mismatch"
    ):
        network_from_checkpoint(path)
    path = _save_ckpt(tmp_path / "b.ckpt", net, {"image_encoder": "small_cnn", "single_head": True})
    with pytest.raises(InputError, match="b.ckpt: .*unexpected"):
        network_from_checkpoint(path)
    path = _save_ckpt(tmp_path / "c.ckpt", net, {"image_encoder": "small_cnn", "no_such_option": 1})
    with pytest.raises(
        InputError, match="c.ckpt: hparams\\['network'\\] does not fit build_network"
    ):
        network_from_checkpoint(path)


def test_network_from_checkpoint_bad_files(tmp_path, net):
    with pytest.raises(InputError, match="missing.ckpt: checkpoint not found"):
        network_from_checkpoint(tmp_path / "missing.ckpt")
    junk = tmp_path / "junk.ckpt"
    junk.write_bytes(b"garbage" * 20)
    with pytest.raises(InputError, match="junk.ckpt: cannot read checkpoint"):
        network_from_checkpoint(junk)
    path = _save_ckpt(
        tmp_path / "pickled.ckpt", net, {"image_encoder": "small_cnn"}, obj=torch.nn.Identity()
    )
    with pytest.raises(InputError, match="pickled.ckpt: checkpoint holds pickled objects"):
        network_from_checkpoint(path)
    assert network_from_checkpoint(path, trusted=True)[0] is not None
    torch.save({"state_dict": {}, "hyper_parameters": {}}, tmp_path / "nonet.ckpt")
    with pytest.raises(InputError, match="nonet.ckpt: hyper_parameters has no 'network'"):
        network_from_checkpoint(tmp_path / "nonet.ckpt")


def test_network_from_a_real_lightning_checkpoint(tmp_path):
    lightning = pytest.importorskip("lightning")
    from lightning_trav.module import TravTask

    task = TravTask(network={"image_encoder": "small_cnn", "image_scale": 2}, loss={"prior": 0.05})
    trainer = lightning.Trainer(
        accelerator="cpu",
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
    )
    trainer.strategy.connect(task)
    trainer.save_checkpoint(tmp_path / "last.ckpt")
    net, hp = network_from_checkpoint(tmp_path / "last.ckpt")
    assert hp["network"]["image_scale"] == 2 and net.image_scale == 2
    image, lidar = _inputs(1, 32, 32, scale=2)
    task.eval()
    with torch.no_grad():
        assert torch.equal(
            task.net(image, lidar)["traversability"], net(image, lidar)["traversability"]
        )


def test_coupled_path_logits_rise_with_traversability():
    torch.manual_seed(0)
    net = build_network("small_cnn").eval()  # the default couples
    image, lidar = _inputs(1, 32, 32)
    start, goal = _heat(1, 32, 32, (4, 4)), _heat(1, 32, 32, (28, 26))
    with torch.no_grad():
        a = net(image, lidar, start, goal)
        net.trav_head.out.bias += 1.0  # logit_T + 1 everywhere, nothing else changes
        b = net(image, lidar, start, goal)
    coupling = float(torch.nn.functional.softplus(net.trav_to_path.detach()))
    assert coupling == pytest.approx(1.0, abs=1e-3)
    torch.testing.assert_close(
        b["path_logits"] - a["path_logits"], torch.full_like(a["path_logits"], coupling)
    )


def test_uncoupled_path_logits_ignore_traversability():
    torch.manual_seed(0)
    net = build_network("small_cnn", trav_coupling=False).eval()
    assert not hasattr(net, "trav_to_path")
    image, lidar = _inputs(1, 32, 32)
    start, goal = _heat(1, 32, 32, (4, 4)), _heat(1, 32, 32, (28, 26))
    with torch.no_grad():
        a = net(image, lidar, start, goal)
        net.trav_head.out.bias += 1.0
        b = net(image, lidar, start, goal)
    assert torch.equal(a["path_logits"], b["path_logits"])
    assert not torch.equal(a["traversability"], b["traversability"])


def test_trav_coupling_must_be_a_bool():
    with pytest.raises(InputError, match="model.network.trav_coupling: 'false' is not true or false"):
        build_network("small_cnn", trav_coupling="false")
