"""Start/goal heatmaps fed to the goal encoder (no torch: training, export and deploy share them)."""

from __future__ import annotations

import numpy as np

# Gaussian width in cells; the network sees the same blob in training and onboard.
DEFAULT_SIGMA = 2.0


def gaussian_heatmap(
    shape: tuple[int, int], cell: tuple[float, float] | None, sigma: float = DEFAULT_SIGMA
) -> np.ndarray:
    """float32 (H, W) Gaussian with peak 1 at (row, col); all zeros when ``cell`` is None."""
    h, w = shape
    if cell is None:
        return np.zeros((h, w), np.float32)
    r, c = float(cell[0]), float(cell[1])
    rows = (np.arange(h, dtype=np.float32) - np.float32(r)) ** 2
    cols = (np.arange(w, dtype=np.float32) - np.float32(c)) ** 2
    return np.exp(-(rows[:, None] + cols[None, :]) / np.float32(2.0 * sigma * sigma)).astype(np.float32)
