"""Tiny randomly initialised DINOv3 checkpoints in Meta's, timm's and transformers' key layouts."""

from __future__ import annotations

from pathlib import Path

import torch

from lightning_trav.models.dinov3 import create_dinov3

# A DINOv3-family ViT small enough for CPU tests (same blocks, RoPE, registers and layer scale).
TINY = {"embed_dim": 32, "depth": 4, "num_heads": 2}


def tiny_dinov3(qkv_bias: bool = True, seed: int = 0) -> torch.nn.Module:
    """Random tiny DINOv3 (timm) with non-trivial layer scales and, optionally, q/v biases."""
    torch.manual_seed(seed)
    m = create_dinov3("dinov3_vits16", qkv_bias=qkv_bias, **TINY)
    with torch.no_grad():
        for name, p in m.named_parameters():
            if name.endswith(("gamma_1", "gamma_2", "q_bias", "v_bias", "reg_token", "cls_token")):
                p.normal_(0.0, 0.5)
    return m.eval()


def to_meta_layout(sd: dict[str, torch.Tensor], seed: int = 1) -> dict[str, torch.Tensor]:
    """Timm keys -> Meta's original dinov3 keys, as in the released .pth.

    storage_tokens, ls*.gamma, a fused qkv bias with a masked (here deliberately non-zero) key
    bias; mask_token and rope periods as in the .pth.
    """
    g = torch.Generator().manual_seed(seed)
    out: dict[str, torch.Tensor] = {}
    dim = sd["cls_token"].shape[-1]
    for k, v in sd.items():
        if k.endswith("attn.v_bias"):
            continue
        if k.endswith("attn.q_bias"):
            vb = sd[k.replace("q_bias", "v_bias")]
            kb = torch.randn(v.shape, generator=g)  # Meta masks it out with bias_mask
            out[k.replace("q_bias", "qkv.bias")] = torch.cat([v, kb, vb])
            out[k.replace("q_bias", "qkv.bias_mask")] = torch.cat(
                [torch.ones_like(v), torch.zeros_like(v), torch.ones_like(v)]
            )
            continue
        k = (
            k.replace("reg_token", "storage_tokens")
            .replace("gamma_1", "ls1.gamma")
            .replace("gamma_2", "ls2.gamma")
        )
        out[k] = v.clone()
    out["mask_token"] = torch.zeros(1, dim)
    out["rope_embed.periods"] = torch.arange(1, dim // 8 + 1, dtype=torch.float32)
    return out


def to_transformers_layout(sd: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """Timm keys -> Hugging Face DINOv3ViTModel keys (convert_dinov3_vit_to_hf.py naming)."""
    out: dict[str, torch.Tensor] = {
        "embeddings.cls_token": sd["cls_token"],
        "embeddings.register_tokens": sd["reg_token"],
        "embeddings.mask_token": torch.zeros_like(sd["cls_token"]),
        "embeddings.patch_embeddings.weight": sd["patch_embed.proj.weight"],
        "embeddings.patch_embeddings.bias": sd["patch_embed.proj.bias"],
        "norm.weight": sd["norm.weight"],
        "norm.bias": sd["norm.bias"],
    }
    depth = 1 + max(int(k.split(".")[1]) for k in sd if k.startswith("blocks."))
    for i in range(depth):
        b, t = f"blocks.{i}.", f"layer.{i}."
        q, kk, v = sd[b + "attn.qkv.weight"].chunk(3, dim=0)
        out.update(
            {
                t + "attention.q_proj.weight": q,
                t + "attention.k_proj.weight": kk,
                t + "attention.v_proj.weight": v,
                t + "attention.o_proj.weight": sd[b + "attn.proj.weight"],
                t + "attention.o_proj.bias": sd[b + "attn.proj.bias"],
                t + "layer_scale1.lambda1": sd[b + "gamma_1"],
                t + "layer_scale2.lambda1": sd[b + "gamma_2"],
                t + "mlp.up_proj.weight": sd[b + "mlp.fc1.weight"],
                t + "mlp.up_proj.bias": sd[b + "mlp.fc1.bias"],
                t + "mlp.down_proj.weight": sd[b + "mlp.fc2.weight"],
                t + "mlp.down_proj.bias": sd[b + "mlp.fc2.bias"],
            }
        )
        for n in ("norm1", "norm2"):
            out[t + n + ".weight"] = sd[b + n + ".weight"]
            out[t + n + ".bias"] = sd[b + n + ".bias"]
        if b + "attn.q_bias" in sd:
            out[t + "attention.q_proj.bias"] = sd[b + "attn.q_bias"]
            out[t + "attention.v_proj.bias"] = sd[b + "attn.v_bias"]
    return {k: v.clone().contiguous() for k, v in out.items()}


def save_timm_safetensors(model: torch.nn.Module, path: Path) -> Path:
    """Timm state dict -> .safetensors file."""
    from safetensors.torch import save_file

    save_file({k: v.contiguous() for k, v in model.state_dict().items()}, str(path))
    return path
