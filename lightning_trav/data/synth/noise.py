"""Smooth random fields (fractal Brownian motion) built cheaply on coarse grids then upsampled."""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter, map_coordinates


def smooth_noise(rng: np.random.Generator, shape: tuple[int, int], res: float, scale_m: float) -> np.ndarray:
    """Zero-mean unit-std noise with features of about ``scale_m`` metres on a ``res`` grid."""
    step = scale_m / 4.0  # coarse spacing; the gaussian below spans ~ scale_m
    h_m, w_m = shape[0] * res, shape[1] * res
    nr, nc = int(np.ceil(h_m / step)) + 8, int(np.ceil(w_m / step)) + 8
    if scale_m <= 2.5 * res:  # already pixel-scale: no cubic upsampling needed
        out = gaussian_filter(rng.standard_normal(shape), sigma=max(scale_m / res / 4.0, 0.3))
    else:
        coarse = gaussian_filter(rng.standard_normal((nr, nc)), sigma=1.5, mode="wrap")
        rows = (np.arange(shape[0]) + 0.5) * res / step + 4.0
        cols = (np.arange(shape[1]) + 0.5) * res / step + 4.0
        out = _upsample(coarse, rows, cols)
    out -= out.mean()
    sd = out.std()
    return out / sd if sd > 0 else out


def _upsample(coarse: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    # Separable cubic interpolation: two 1-D passes are far cheaper than a 2-D map_coordinates.
    tmp = map_coordinates(coarse, np.meshgrid(rows, np.arange(coarse.shape[1]), indexing="ij"), order=3)
    return map_coordinates(tmp, np.meshgrid(np.arange(len(rows)), cols, indexing="ij"), order=3)


def fbm(
    rng: np.random.Generator, shape: tuple[int, int], res: float, scales_m: list[float], weights: list[float]
) -> np.ndarray:
    """Weighted sum of :func:`smooth_noise` octaves (not renormalised: weights set the mix)."""
    out = np.zeros(shape)
    for s, w in zip(scales_m, weights):
        out += w * smooth_noise(rng, shape, res, s)
    return out


def to_unit(a: np.ndarray) -> np.ndarray:
    """Map a field to [0, 1] by its normal CDF-like squash (keeps the spatial pattern)."""
    return 0.5 * (1.0 + np.tanh(a / 1.5))
