"""DINOv3 loading from local files: Meta .pth, timm .safetensors, transformers .safetensors."""

from __future__ import annotations

import pytest
import torch
from safetensors.torch import save_file

from lightning_trav import InputError
from lightning_trav.models.dinov3 import detect_layout, load_dinov3, read_state_dict
from tests.models.dino_checkpoints import (
    TINY,
    save_timm_safetensors,
    tiny_dinov3,
    to_meta_layout,
    to_transformers_layout,
)


def _features(model: torch.nn.Module, x: torch.Tensor) -> list[torch.Tensor]:
    with torch.no_grad():
        return model.forward_intermediates(
            x, indices=[0, 1, 2, 3], norm=True, intermediates_only=True
        )


def _assert_same_features(a: torch.nn.Module, b: torch.nn.Module) -> None:
    x = torch.rand(2, 3, 48, 64, generator=torch.Generator().manual_seed(3))
    for fa, fb in zip(_features(a, x), _features(b.eval(), x)):
        assert fa.shape == fb.shape
        torch.testing.assert_close(fa, fb, rtol=0, atol=1e-6)


@pytest.mark.parametrize("qkv_bias", [True, False])
def test_meta_pth_loads_identically(tmp_path, qkv_bias):
    src = tiny_dinov3(qkv_bias=qkv_bias)
    meta = to_meta_layout(src.state_dict())
    if not qkv_bias:  # distilled L/B/S: Meta files still hold a qkv.bias, all zero
        for k in [k for k in meta if k.endswith("attn.qkv.weight")]:
            meta[k.replace("weight", "bias")] = torch.zeros(meta[k].shape[0])
    assert detect_layout(meta) == "meta"
    path = tmp_path / "dinov3_tiny_pretrain.pth"
    torch.save(meta, path)
    model, digest = load_dinov3("dinov3_vits16", path, **TINY)
    assert len(digest) == 16
    assert any(k.endswith("q_bias") for k in model.state_dict()) == qkv_bias
    _assert_same_features(src, model)


def test_meta_pth_nested_in_training_checkpoint(tmp_path):
    src = tiny_dinov3()
    path = tmp_path / "train.pth"
    torch.save(
        {"teacher": {"backbone." + k: v for k, v in to_meta_layout(src.state_dict()).items()}}, path
    )
    model, _ = load_dinov3("dinov3_vits16", path, **TINY)
    _assert_same_features(src, model)


def test_timm_safetensors_loads_identically(tmp_path):
    src = tiny_dinov3()
    path = save_timm_safetensors(src, tmp_path / "model.safetensors")
    assert detect_layout(read_state_dict(path)) == "timm"
    model, _ = load_dinov3("dinov3_vits16", path, **TINY)
    _assert_same_features(src, model)


def test_transformers_safetensors_loads_identically(tmp_path):
    src = tiny_dinov3()
    path = tmp_path / "hf.safetensors"
    save_file(to_transformers_layout(src.state_dict()), str(path))
    assert detect_layout(read_state_dict(path)) == "transformers"
    model, _ = load_dinov3("dinov3_vits16", path, **TINY)
    _assert_same_features(src, model)


def test_digest_identifies_the_weights(tmp_path):
    a = save_timm_safetensors(tiny_dinov3(seed=0), tmp_path / "a.safetensors")
    b = save_timm_safetensors(tiny_dinov3(seed=1), tmp_path / "b.safetensors")
    assert load_dinov3("dinov3_vits16", a, **TINY)[1] != load_dinov3("dinov3_vits16", b, **TINY)[1]


def test_missing_path_names_the_file(tmp_path):
    missing = tmp_path / "nowhere" / "dinov3_vitl16_sat.pth"
    with pytest.raises(
        InputError, match="nowhere/dinov3_vitl16_sat.pth: DINOv3 weights file not found"
    ):
        load_dinov3("dinov3_vitl16_sat", missing)


@pytest.mark.parametrize("name", ["broken.pth", "broken.safetensors"])
def test_corrupt_file_is_input_error(tmp_path, name):
    path = tmp_path / name
    path.write_bytes(b"\x00not a checkpoint" * 10)
    with pytest.raises(InputError, match=f"{name}: cannot read weights"):
        load_dinov3("dinov3_vits16", path, **TINY)


def test_wrong_architecture_is_input_error(tmp_path):
    path = save_timm_safetensors(tiny_dinov3(), tmp_path / "tiny.safetensors")
    with pytest.raises(InputError, match="tiny.safetensors: does not match dinov3_vits16.*missing"):
        load_dinov3("dinov3_vits16", path, embed_dim=32, depth=6, num_heads=2)
    with pytest.raises(InputError, match="shape mismatch"):
        load_dinov3("dinov3_vits16", path, embed_dim=64, depth=4, num_heads=2)


def test_not_a_dinov3_checkpoint(tmp_path):
    path = tmp_path / "resnet.pth"
    torch.save({"conv1.weight": torch.zeros(8, 3, 3, 3)}, path)
    with pytest.raises(InputError, match="resnet.pth: not a DINOv3 checkpoint"):
        load_dinov3("dinov3_vits16", path, **TINY)


def test_pickled_code_is_refused(tmp_path):
    path = tmp_path / "evil.pth"
    torch.save({"cls_token": torch.zeros(1, 1, 32), "obj": torch.nn.Linear(2, 2)}, path)
    with pytest.raises(InputError, match="evil.pth: cannot read weights"):
        read_state_dict(path)
