"""Route metrics for the benchmark: length in metres, mean cost along a route, cells to world."""

from __future__ import annotations

import itertools
import math

import numpy as np

from lightning_trav.geo.grid import SceneGrid
from lightning_trav.geo.polyline import segment_lengths


def path_length(cells: np.ndarray, res: float) -> float:
    """Polyline length of a route of (row, col) cells (int or continuous), in metres."""
    p = np.asarray(cells, dtype=np.float64)
    if len(p) < 2:
        return 0.0
    return float(segment_lengths(p).sum() * res)


def path_mean_cost(cost: np.ndarray, cells: np.ndarray) -> float:
    """Length-weighted mean cost along a route of (row, col) cells.

    Each segment counts its length times the mean of its end cells' costs (the planner's edge
    rule, so a planned route gives its cost term divided by its length). Segments longer than
    1.5 cells (rasterised GPS traces jump) are split at <= 1 cell spacing with nearest-cell
    look-ups; continuous coordinates use the cell they fall in (integer = cell centre).
    Segments touching a non-finite cell are left out; NaN if nothing is left, or the cell's
    cost for a single-cell route.
    """
    c = np.asarray(cost, dtype=np.float64)
    p = np.asarray(cells, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) == 0:
        raise ValueError(f"path_mean_cost: expected (N, 2) cells, got shape {p.shape}")
    pts = [p[:1]]
    for a, b in itertools.pairwise(p):
        length = float(np.hypot(*(b - a)))
        n = math.ceil(length) if length > 1.5 else 1
        t = np.arange(1, n + 1, dtype=np.float64)[:, None] / n
        pts.append(a + t * (b - a))
    q = np.concatenate(pts)
    r = np.clip(np.floor(q[:, 0] + 0.5).astype(np.int64), 0, c.shape[0] - 1)
    k = np.clip(np.floor(q[:, 1] + 0.5).astype(np.int64), 0, c.shape[1] - 1)
    v = c[r, k]
    if len(q) == 1:
        return float(v[0])
    seg = segment_lengths(q)
    mid = 0.5 * (v[:-1] + v[1:])
    ok = np.isfinite(mid) & (seg > 0)
    if not ok.any():
        return float(v[0]) if not (seg > 0).any() and np.isfinite(v[0]) else float("nan")
    return float((mid[ok] * seg[ok]).sum() / seg[ok].sum())


def cells_to_world(grid: SceneGrid, cells: np.ndarray) -> np.ndarray:
    """(N, 2) world x, y of route cell centres in the grid's CRS."""
    p = np.asarray(cells)
    x, y = grid.cell_to_world(p[:, 0], p[:, 1])
    return np.stack([x, y], axis=1)


def world_to_cells(grid: SceneGrid, xy: np.ndarray) -> np.ndarray:
    """(N, 2) continuous (row, col) of world points, integer at cell centres (inverse of cells_to_world)."""
    p = np.asarray(xy, dtype=np.float64)
    r, k = grid.world_to_pixel(p[:, 0], p[:, 1])
    return np.stack([r - 0.5, k - 0.5], axis=1)
