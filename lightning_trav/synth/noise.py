"""Smooth random fields (fractal Brownian motion) built cheaply on coarse grids then upsampled."""

from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.ndimage import gaussian_filter


def _cubic_weights(pos: np.ndarray, n: int) -> sparse.csr_matrix:
    """Sparse (len(pos), n) Catmull-Rom interpolation matrix: C1-smooth, so slopes have no kinks."""
    i = np.floor(pos).astype(np.int64)
    t = pos - i
    w = np.stack([
        (-t**3 + 2 * t**2 - t) / 2,
        (3 * t**3 - 5 * t**2 + 2) / 2,
        (-3 * t**3 + 4 * t**2 + t) / 2,
        (t**3 - t**2) / 2,
    ], axis=1)
    cols = np.clip(i[:, None] - 1 + np.arange(4)[None, :], 0, n - 1)
    rows = np.repeat(np.arange(len(pos)), 4)
    return sparse.csr_matrix((w.ravel(), (rows, cols.ravel())), shape=(len(pos), n))  # duplicates summed


def smooth_noise(rng: np.random.Generator, shape: tuple[int, int], res: float, scale_m: float) -> np.ndarray:
    """Zero-mean unit-std noise with features of about ``scale_m`` metres on a ``res`` grid."""
    step = scale_m / 4.0  # coarse spacing; the gaussian below spans ~ scale_m
    if step <= res:  # pixel-scale texture: filter white noise on the output grid directly
        out = gaussian_filter(rng.standard_normal(shape), sigma=1.5 * step / res)
    else:
        nr = int(np.ceil(shape[0] * res / step)) + 8
        nc = int(np.ceil(shape[1] * res / step)) + 8
        coarse = gaussian_filter(rng.standard_normal((nr, nc)), sigma=1.5, mode="wrap")
        wr = _cubic_weights((np.arange(shape[0]) + 0.5) * res / step + 4.0, nr)
        wc = _cubic_weights((np.arange(shape[1]) + 0.5) * res / step + 4.0, nc)
        out = np.asarray((wc @ (wr @ coarse).T).T)  # separable upsampling: two sparse products
    out -= out.mean()
    sd = out.std()
    return out / sd if sd > 0 else out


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
