"""Fixtures of the export tests: TravTask checkpoints (small CNN, tiny DINOv3), trained-like weights, exports."""

from __future__ import annotations

from pathlib import Path

import pytest

SMALL_NET = {"image_scale": 2}
# A tiny random DINOv3 (timm Eva, RoPE) at a fixed 32-cell tile: 64 px imagery = 4x4 patches.
TINY_DINO_NET = {
    "image_encoder": "dinov3_vits16", "image_scale": 2, "tile": 32, "load_weights": False,
    "encoder_kwargs": {"embed_dim": 32, "depth": 2, "num_heads": 2, "fpn_width": 32, "n_levels": 2},
}


def save_task_checkpoint(path: Path, network: dict, seed: int = 0) -> Path:
    """A real Lightning checkpoint of a TravTask with the spread of a trained model (no fit).

    Untrained, imagery has no effect and T is flat (tests/helpers/trained_like.py): parity and
    reduced-precision checks would then pass for an export that ignored its imagery.
    """
    from tests.helpers.trained_like import save_trained_like_checkpoint

    return save_trained_like_checkpoint(path, network, seed)


@pytest.fixture(scope="session")
def small_ckpt(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Checkpoint of a small-CNN TravTask (image_scale 2)."""
    return save_task_checkpoint(tmp_path_factory.mktemp("ckpt") / "small.ckpt", SMALL_NET)


@pytest.fixture(scope="session")
def small_onnx(small_ckpt: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``lightning-trav export --ckpt small.ckpt --out model.onnx --tile 64 --g-res 1 --fp16`` (the real CLI)."""
    from lightning_trav_export.__main__ import cli

    out = tmp_path_factory.mktemp("onnx") / "model.onnx"
    assert cli(["--ckpt", str(small_ckpt), "--out", str(out), "--tile", "64", "--g-res", "1.0", "--fp16"]) == 0
    return out


@pytest.fixture(scope="session")
def dino_ckpt(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Checkpoint of a tiny random DINOv3 TravTask with a fixed 32-cell tile."""
    return save_task_checkpoint(tmp_path_factory.mktemp("ckpt") / "dino.ckpt", TINY_DINO_NET)
