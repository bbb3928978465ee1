"""Scene imagery at the model's scale, resampled as training does, in numpy (no torch)."""

from __future__ import annotations

import numpy as np

from lightning_trav import InputError


def _bilinear_axis(n_src: int, n_out: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Source indices and weights of a bilinear resize to ``n_out`` (torch, align_corners=False)."""
    src = np.maximum((np.arange(n_out) + 0.5) * (n_src / n_out) - 0.5, 0.0)
    i0 = np.minimum(np.floor(src).astype(np.int64), n_src - 1)
    i1 = np.minimum(i0 + 1, n_src - 1)
    return i0, i1, (src - i0).astype(np.float32)


def _area_axis(x: np.ndarray, n_out: int, axis: int) -> np.ndarray:
    """Adaptive average pooling along ``axis``, as torch's ``mode='area'``.

    Bins floor(i n/m) .. ceil((i+1) n/m), via cumulative sums so that any ratio costs O(n) memory.
    """
    n = x.shape[axis]
    i = np.arange(n_out)
    a = (i * n) // n_out
    b = -((-(i + 1) * n) // n_out)
    cs = np.cumsum(x, axis=axis, dtype=np.float64)
    cs = np.concatenate([np.zeros_like(np.take(cs, [0], axis=axis)), cs], axis=axis)
    shape = [1] * x.ndim
    shape[axis] = n_out
    out = (np.take(cs, b, axis=axis) - np.take(cs, a, axis=axis)) / (b - a).reshape(shape)
    return out.astype(np.float32)


def _bilinear_resize_axis(x: np.ndarray, n_out: int, axis: int) -> np.ndarray:
    i0, i1, wt = _bilinear_axis(x.shape[axis], n_out)
    shape = [1] * x.ndim
    shape[axis] = n_out
    wt = wt.reshape(shape)
    return np.take(x, i0, axis=axis) * (1 - wt) + np.take(x, i1, axis=axis) * wt


def imagery_at_scale(rgb: np.ndarray, img_factor: int, image_scale: int, source: str) -> np.ndarray:
    """Scene imagery at the model's ``image_scale`` px per cell, resampled as training does.

    As ``lightning_trav.data.training.dataset.resample_imagery``: area mean down, bilinear up, any ratio;
    float32 [0, 1] when resampled, the uint8 original otherwise (tiled inference scales uint8
    tiles itself).
    """
    if img_factor == image_scale:
        return rgb
    if img_factor <= 0 or image_scale <= 0:
        raise InputError(f"{source}: invalid imagery scale {img_factor} px per cell (model: {image_scale})")
    x = rgb.astype(np.float32) / np.float32(255.0)
    h, w = x.shape[1:]
    out_h, out_w = h // img_factor * image_scale, w // img_factor * image_scale
    if image_scale < img_factor:  # training decides by the row count: area when shrinking
        return _area_axis(_area_axis(x, out_h, 1), out_w, 2)
    return _bilinear_resize_axis(_bilinear_resize_axis(x, out_h, 1), out_w, 2).astype(np.float32)
