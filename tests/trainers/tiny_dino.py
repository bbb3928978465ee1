"""A tiny randomly initialised DINOv3-SAT-family checkpoint on disk, to run paper.yaml on a CPU."""

from __future__ import annotations

from pathlib import Path

import torch
from safetensors.torch import save_file

from lightning_trav.models.dinov3 import create_dinov3

# Same architecture family as ViT-L/16 (RoPE, registers, layer scale), CPU-sized.
TINY_VIT = {"embed_dim": 32, "depth": 4, "num_heads": 2}
ENCODER_KWARGS = "{" + ", ".join(f"{k}: {v}" for k, v in {**TINY_VIT, "fpn_width": 16}.items()) + "}"


def write_tiny_dinov3(path: Path, seed: int = 0) -> Path:
    """Save a tiny vit_large_patch16_dinov3-family backbone as timm .safetensors."""
    torch.manual_seed(seed)
    model = create_dinov3("dinov3_vitl16_sat", **TINY_VIT)
    save_file({k: v.contiguous() for k, v in model.state_dict().items()}, str(path))
    return path


def tiny_paper_overrides(weights: Path, tmp: Path) -> list[str]:
    """CLI overrides that shrink paper.yaml to a CPU smoke run (the encoder swapped for a tiny one)."""
    return [
        "--trainer.accelerator", "cpu", "--trainer.devices", "1",
        "--model.init_args.network.weights", str(weights),
        "--model.init_args.network.tile", "32",
        "--model.init_args.network.encoder_kwargs", ENCODER_KWARGS,
        "--model.init_args.feature_cache_dir", str(tmp / "feature_cache"),
        "--model.init_args.feature_cache_gb", "0.1",
        "--model.init_args.predict_tile", "32", "--model.init_args.predict_overlap", "8",
        "--data.init_args.crop", "32", "--data.init_args.batch_size", "2", "--data.init_args.num_workers", "0",
        "--data.init_args.samples_per_epoch", "4", "--data.init_args.eval_samples_per_scene", "2",
        "--data.init_args.prior_samples", "8", "--data.init_args.window_stride", "8",
        "--trainer.enable_progress_bar", "false", "--trainer.enable_model_summary", "false",
    ]
