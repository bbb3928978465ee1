"""Imagery encoders, selected by name: the frozen DINOv3-SAT ViT and a small CPU-trainable CNN.

Every encoder splits into two calls so that a frozen backbone's output can be cached:

* ``encode(image) -> Tensor`` the (possibly frozen) backbone, image in [0, 1] (normalised here);
* ``decode(feats, size) -> (B, out_channels, *size)`` the trainable part, to the fusion grid.

Attributes: ``frozen`` (encode has no trainable parameters), ``encoder_id`` (architecture and
weights identity, for cache keys), ``fixed_tile`` (LiDAR cells per side the encoder must see,
or None), ``pixel_multiple`` (imagery side lengths must be multiples of it), ``mean``/``std``.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import nn

from lightning_trav import InputError
from lightning_trav.models.dinov3 import DINOV3_VARIANTS, create_dinov3, load_dinov3
from lightning_trav.models.fpn import FPN, SimplePyramid, conv_norm_act

# Small-CNN normalisation: generic RGB orthophoto statistics; the CNN learns its own scale anyway.
RGB_MEAN = (0.45, 0.45, 0.40)
RGB_STD = (0.22, 0.20, 0.20)


class ImageEncoder(nn.Module):
    """Base: normalisation buffers and the encode/decode split."""

    frozen: bool = False
    fixed_tile: int | None = None
    pixel_multiple: int = 1
    encoder_id: str = ""

    def __init__(self, mean: tuple[float, ...], std: tuple[float, ...]) -> None:
        super().__init__()
        self.register_buffer("mean", torch.tensor(mean, dtype=torch.float32).view(1, 3, 1, 1))
        self.register_buffer("std", torch.tensor(std, dtype=torch.float32).view(1, 3, 1, 1))

    def normalise(self, image: torch.Tensor) -> torch.Tensor:
        """[0, 1] RGB -> standardised input of the backbone."""
        return (image - self.mean) / self.std

    def encode(self, image: torch.Tensor) -> torch.Tensor:  # pragma: no cover - abstract
        """(B,3,H,W) imagery in [0,1] -> backbone features (what a frozen encoder's cache holds)."""
        raise NotImplementedError

    def decode(self, feats: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:  # pragma: no cover - abstract
        """Backbone features -> (B, out_channels, *size) at the fusion grid."""
        raise NotImplementedError


class SmallCNNEncoder(ImageEncoder):
    """Strided CNN (strides 2-16) + FPN to stride 4, ~0.2 M parameters: trains on a CPU."""

    def __init__(
        self,
        out_channels: int = 64,
        widths: tuple[int, int, int, int] = (16, 32, 64, 96),
        fpn_width: int = 48,
        fixed_tile: int | None = None,
    ) -> None:
        super().__init__(RGB_MEAN, RGB_STD)
        w0, w1, w2, w3 = widths
        self.stem = nn.Sequential(conv_norm_act(3, w0, stride=2), conv_norm_act(w0, w0))
        self.s4 = nn.Sequential(conv_norm_act(w0, w1, stride=2), conv_norm_act(w1, w1))
        self.s8 = nn.Sequential(conv_norm_act(w1, w2, stride=2), conv_norm_act(w2, w2))
        self.s16 = nn.Sequential(conv_norm_act(w2, w3, stride=2), conv_norm_act(w3, w3))
        self.fpn = FPN([w1, w2, w3], fpn_width)
        self.proj = nn.Conv2d(fpn_width, out_channels, 1)
        self.fixed_tile = fixed_tile
        self.encoder_id = f"small_cnn-{'x'.join(map(str, widths))}-fpn{fpn_width}"

    def encode(self, image: torch.Tensor) -> torch.Tensor:
        """(B,3,Hi,Wi) -> (B, fpn_width, ~Hi/4, ~Wi/4) (trainable, never cached)."""
        x = self.stem(self.normalise(image))
        f4 = self.s4(x)
        f8 = self.s8(f4)
        f16 = self.s16(f8)
        return self.fpn([f4, f8, f16])

    def decode(self, feats: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
        """Project to ``out_channels`` and resample to the fusion grid."""
        return F.interpolate(self.proj(feats), size=size, mode="bilinear", align_corners=False)


class DINOv3Encoder(ImageEncoder):
    """Frozen DINOv3 ViT with a trainable simple-pyramid + FPN decoder.

    ``encode`` concatenates ``n_levels`` evenly spaced blocks (final-normed, DINOv2/3 convention)
    on channels; ``decode`` = simple pyramid + FPN + 1x1 to ``out_channels``.
    """

    def __init__(
        self,
        variant: str = "dinov3_vitl16_sat",
        weights: str | Path | None = None,
        out_channels: int = 64,
        n_levels: int = 4,
        fpn_width: int = 256,
        fixed_tile: int | None = 1024,
        frozen: bool = True,
        require_weights: bool = True,
        **timm_kwargs,
    ) -> None:
        v = DINOV3_VARIANTS.get(variant)
        if v is None:
            raise InputError(
                f"image_encoder: unknown DINOv3 variant {variant!r} (known: {sorted(DINOV3_VARIANTS)})"
            )
        super().__init__(v.mean, v.std)
        if weights is not None and require_weights:
            self.backbone, digest = load_dinov3(variant, weights, **timm_kwargs)
        elif require_weights:
            raise InputError(
                f"weights: {variant} needs a local weights file (Meta .pth or timm/transformers .safetensors)"
            )
        else:
            # Weights come from elsewhere (a training checkpoint's state_dict): architecture only.
            self.backbone, digest = (
                create_dinov3(
                    variant, qkv_bias=bool(timm_kwargs.pop("qkv_bias", False)), **timm_kwargs
                ),
                "ckpt",
            )
        depth = len(self.backbone.blocks)
        self.levels = [round((i + 1) * depth / n_levels) - 1 for i in range(n_levels)]
        self.dim = self.backbone.embed_dim
        self.patch = self.backbone.patch_embed.patch_size[0]
        self.pixel_multiple = self.patch
        self.fixed_tile = fixed_tile
        self.frozen = frozen
        self.encoder_id = (
            f"{variant}-d{self.dim}x{depth}-L{'.'.join(map(str, self.levels))}-{digest}"
        )
        if frozen:
            self.backbone.requires_grad_(False)
            self.backbone.eval()
        self.pyramid = SimplePyramid(self.dim, n_levels, fpn_width)
        self.fpn = FPN([fpn_width] * n_levels, fpn_width)
        self.proj = nn.Conv2d(fpn_width, out_channels, 1)

    def train(self, mode: bool = True) -> DINOv3Encoder:
        """Keep a frozen backbone in eval mode (no dropout / drop-path / RoPE jitter) always."""
        super().train(mode)
        if self.frozen:
            self.backbone.eval()
        return self

    def encode(self, image: torch.Tensor) -> torch.Tensor:
        """(B,3,Hi,Wi), Hi, Wi multiples of 16 -> (B, n_levels*dim, Hi/16, Wi/16)."""
        with torch.set_grad_enabled(torch.is_grad_enabled() and not self.frozen):
            levels = self.backbone.forward_intermediates(
                self.normalise(image),
                indices=self.levels,
                norm=True,
                output_fmt="NCHW",
                intermediates_only=True,
            )
        return torch.cat(levels, dim=1)

    def decode(self, feats: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
        """Cached or fresh ``encode`` output -> (B, out_channels, *size)."""
        levels = list(torch.split(feats.to(self.proj.weight.dtype), self.dim, dim=1))
        x = self.fpn(self.pyramid(levels))
        return F.interpolate(self.proj(x), size=size, mode="bilinear", align_corners=False)


def _dinov3_factory(variant: str) -> Callable[..., ImageEncoder]:
    def make(**kw) -> ImageEncoder:
        return DINOv3Encoder(variant=variant, **kw)

    return make


IMAGE_ENCODERS: dict[str, Callable[..., ImageEncoder]] = {
    "small_cnn": SmallCNNEncoder,
    **{name: _dinov3_factory(name) for name in DINOV3_VARIANTS},
}


def build_image_encoder(name: str, **kwargs) -> ImageEncoder:
    """Instantiate the encoder registered under ``name`` (see IMAGE_ENCODERS)."""
    if name not in IMAGE_ENCODERS:
        raise InputError(
            f"image_encoder: unknown encoder {name!r} (known: {sorted(IMAGE_ENCODERS)})"
        )
    return IMAGE_ENCODERS[name](**kwargs)
