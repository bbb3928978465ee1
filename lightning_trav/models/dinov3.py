"""DINOv3 ViT backbones from timm, with weights read from a local file in any common layout.

The weights cannot be downloaded at training time (no network on most robot/GPU boxes), so the
backbone is always built with ``pretrained=False`` and its state dict is read from ``weights``:

* Meta's original ``.pth`` (``dinov3_vitl16_pretrain_sat493m-*.pth``: ``storage_tokens``,
  ``blocks.N.ls1.gamma``, fused ``qkv`` with a masked key bias) -> timm's own
  ``checkpoint_filter_fn`` converts it;
* timm ``.safetensors`` / ``.pth`` (``reg_token``, ``gamma_1``, ``q_bias``/``v_bias``) -> as is;
* Hugging Face transformers ``DINOv3ViTModel`` safetensors (``embeddings.register_tokens``,
  ``layer.N.attention.q_proj``, ``layer_scale1.lambda1``) -> mapped to Meta's layout first, then
  through the same timm filter, so there is one conversion path to timm.

Whether the checkpoint carries non-zero query/value biases decides the timm architecture
(``qkv_bias``), so that a bias is never dropped silently.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass
from pathlib import Path

import torch
from torch import nn

from lightning_trav import InputError
from lightning_trav.models.state_dict import state_dict_mismatch

# SAT-493M (Maxar) normalisation, from timm's vit_large_patch16_dinov3.sat493m config.
SAT_MEAN = (0.430, 0.411, 0.296)
SAT_STD = (0.213, 0.156, 0.143)
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


@dataclass(frozen=True)
class DinoVariant:
    """A DINOv3 backbone: timm architecture name and the normalisation of its pretraining data."""

    timm_name: str
    mean: tuple[float, float, float]
    std: tuple[float, float, float]


DINOV3_VARIANTS: dict[str, DinoVariant] = {
    "dinov3_vitl16_sat": DinoVariant("vit_large_patch16_dinov3", SAT_MEAN, SAT_STD),
    "dinov3_vitl16": DinoVariant("vit_large_patch16_dinov3", IMAGENET_MEAN, IMAGENET_STD),
    "dinov3_vitb16": DinoVariant("vit_base_patch16_dinov3", IMAGENET_MEAN, IMAGENET_STD),
    "dinov3_vits16": DinoVariant("vit_small_patch16_dinov3", IMAGENET_MEAN, IMAGENET_STD),
}

# Wrappers that training frameworks put around a state dict, outermost first.
_NESTED_KEYS = ("model_ema", "teacher", "model", "module", "state_dict")
_PREFIXES = ("backbone.", "module.", "model.", "dinov3_vit.", "encoder.")


def file_digest(path: str | Path) -> str:
    """Short sha256 of a file's bytes (identifies a weights file in cache keys)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 22), b""):
            h.update(chunk)
    return h.hexdigest()[:16]


def read_state_dict(path: str | Path) -> dict[str, torch.Tensor]:
    """Read a ``.safetensors`` or torch ``.pth``/``.pt``/``.bin`` file into a flat tensor dict."""
    path = Path(path)
    if not path.is_file():
        raise InputError(
            f"{path}: DINOv3 weights file not found (set the network's `weights` to a local file)"
        )
    try:
        if path.suffix == ".safetensors":
            from safetensors.torch import load_file

            sd = load_file(str(path), device="cpu")
        else:
            # weights_only: a downloaded checkpoint must not be able to run code when loaded.
            sd = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001 - any reader failure is a bad file to the user
        msg = str(e).splitlines()[0][:200] if str(e) else type(e).__name__
        raise InputError(f"{path}: cannot read weights ({type(e).__name__}: {msg})") from None
    if not isinstance(sd, dict):
        raise InputError(f"{path}: not a state dict (got {type(sd).__name__})")
    for key in _NESTED_KEYS:
        if isinstance(sd.get(key), dict):
            sd = sd[key]
    sd = {k: v for k, v in sd.items() if isinstance(v, torch.Tensor)}
    if not sd:
        raise InputError(f"{path}: holds no tensors")
    return _strip_prefix(sd)


def _strip_prefix(sd: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """Drop a wrapper prefix shared by the backbone keys (``backbone.``, ``model.``, ...)."""
    for _ in range(3):
        for p in _PREFIXES:
            if any(k.startswith((p + "cls_token", p + "embeddings.")) for k in sd):
                sd = {k[len(p) :]: v for k, v in sd.items() if k.startswith(p)}
                break
        else:
            return sd
    return sd


def detect_layout(sd: dict[str, torch.Tensor]) -> str:
    """'meta', 'timm' or 'transformers' (raises InputError-free ValueError if none fits)."""
    if "embeddings.cls_token" in sd or "embeddings.register_tokens" in sd:
        return "transformers"
    if "storage_tokens" in sd:
        return "meta"
    if "reg_token" in sd or "cls_token" in sd:
        return "timm"
    raise ValueError(
        "no DINOv3 key layout recognised (expected cls_token/storage_tokens/embeddings.*)"
    )


_HF_RENAMES = (
    (r"^embeddings\.cls_token$", "cls_token"),
    (r"^embeddings\.mask_token$", "mask_token"),
    (r"^embeddings\.register_tokens$", "storage_tokens"),
    (r"^embeddings\.patch_embeddings\.(proj\.)?(weight|bias)$", r"patch_embed.proj.\2"),
    (r"^layer\.(\d+)\.norm(\d)\.", r"blocks.\1.norm\2."),
    (r"^layer\.(\d+)\.attention\.o_proj\.", r"blocks.\1.attn.proj."),
    (r"^layer\.(\d+)\.layer_scale(\d)\.lambda1$", r"blocks.\1.ls\2.gamma"),
    (r"^layer\.(\d+)\.mlp\.gate_proj\.", r"blocks.\1.mlp.w1."),
    (r"^layer\.(\d+)\.mlp\.down_proj\.", r"blocks.\1.mlp.DOWN."),
    (r"^layer\.(\d+)\.mlp\.up_proj\.", r"blocks.\1.mlp.UP."),
)


def transformers_to_meta(sd: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """Map Hugging Face DINOv3ViTModel keys onto Meta's original layout (fused qkv, ls*.gamma)."""
    gated = any(".mlp.gate_proj." in k for k in sd)
    out: dict[str, torch.Tensor] = {}
    qkv: dict[str, dict[str, torch.Tensor]] = {}
    for k, v in sd.items():
        m = re.match(r"^layer\.(\d+)\.attention\.([qkv])_proj\.(weight|bias)$", k)
        if m:
            qkv.setdefault(f"blocks.{m.group(1)}.attn.qkv.{m.group(3)}", {})[m.group(2)] = v
            continue
        if k.startswith("rope_embeddings") or k.endswith(".inv_freq"):
            continue
        new = k
        for pat, rep in _HF_RENAMES:
            new = re.sub(pat, rep, new)
        # SwiGLU in Meta's code: w3(silu(w1 x) * w2 x); plain MLP: fc2(gelu(fc1 x)).
        new = new.replace(".mlp.UP.", ".mlp.w2." if gated else ".mlp.fc1.")
        new = new.replace(".mlp.DOWN.", ".mlp.w3." if gated else ".mlp.fc2.")
        out[new] = v
    for key, parts in qkv.items():
        if key.endswith("weight"):
            out[key] = torch.cat([parts["q"], parts["k"], parts["v"]], dim=0)
        else:
            # DINOv3 masks the key bias to zero; transformers stores no k bias at all.
            q = parts["q"]
            out[key] = torch.cat([q, parts.get("k", torch.zeros_like(q)), parts["v"]], dim=0)
    return out


def _qv_bias_nonzero(qkv_bias: torch.Tensor) -> bool:
    """Whether the q or v third of a fused qkv bias holds any non-zero value (k is masked)."""
    q, _, v = qkv_bias.chunk(3, dim=-1)
    return bool(q.abs().max() > 0) or bool(v.abs().max() > 0)


def normalise_layout(sd: dict[str, torch.Tensor]) -> tuple[dict[str, torch.Tensor], str]:
    """-> (state dict, 'meta' | 'timm'): transformers files are mapped to Meta's layout."""
    layout = detect_layout(sd)
    if layout == "transformers":
        return transformers_to_meta(sd), "meta"
    return sd, layout


def has_qkv_bias(sd: dict[str, torch.Tensor], layout: str) -> bool:
    """Whether a 'meta' or 'timm' state dict carries query/value biases that are not all zero."""
    if layout == "timm":
        return any(k.endswith("attn.q_bias") for k in sd)
    return any(_qv_bias_nonzero(v) for k, v in sd.items() if k.endswith("attn.qkv.bias"))


def to_timm_state_dict(sd: dict[str, torch.Tensor], model: nn.Module) -> dict[str, torch.Tensor]:
    """Convert a DINOv3 state dict of any supported layout to ``model``'s (timm Eva) keys."""
    from timm.models.eva import checkpoint_filter_fn

    sd, layout = normalise_layout(sd)
    if layout == "meta":
        if not any(k.endswith("attn.q_bias") for k in model.state_dict()):
            if has_qkv_bias(sd, layout):
                raise ValueError(
                    "checkpoint has non-zero q/v biases but the model was built without them"
                )
            # All-zero biases (the distilled L/B/S models): drop them here, timm would print per block.
            sd = {k: v for k, v in sd.items() if not k.endswith("attn.qkv.bias")}
        return checkpoint_filter_fn(sd, model)
    # timm files may carry the fixed RoPE buffers or a classifier head; neither is a parameter here.
    own = model.state_dict()
    return {
        k: v
        for k, v in sd.items()
        if not (k.startswith("rope.") and k not in own) and not k.startswith("head.")
    }


def create_dinov3(variant: str, qkv_bias: bool = False, **timm_kwargs) -> nn.Module:
    """A randomly initialised timm DINOv3 backbone (``timm_kwargs`` shrink it for tests)."""
    import timm

    if variant not in DINOV3_VARIANTS:
        raise InputError(
            f"image_encoder: unknown DINOv3 variant {variant!r} (known: {sorted(DINOV3_VARIANTS)})"
        )
    kw = {"pretrained": False, "num_classes": 0, "qkv_bias": qkv_bias}
    kw.update(timm_kwargs)
    return timm.create_model(DINOV3_VARIANTS[variant].timm_name, **kw)


def load_dinov3(variant: str, weights: str | Path, **timm_kwargs) -> tuple[nn.Module, str]:
    """Build the timm backbone for ``variant`` and load ``weights``; returns (model, file digest)."""
    path = Path(weights)
    sd = read_state_dict(path)
    try:
        sd, layout = normalise_layout(sd)
    except ValueError as e:
        raise InputError(f"{path}: not a DINOv3 checkpoint ({e})") from None
    model = create_dinov3(variant, qkv_bias=has_qkv_bias(sd, layout), **timm_kwargs)
    converted = to_timm_state_dict(sd, model)
    own = model.state_dict()
    detail = state_dict_mismatch(own, converted)
    if detail:
        raise InputError(f"{path}: does not match {variant} ({layout} layout): {detail}")
    model.load_state_dict(converted, strict=True)
    return model, file_digest(path)
