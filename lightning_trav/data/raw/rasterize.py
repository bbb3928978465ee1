"""The project's one polyline rasteriser: world polylines -> dense 8-connected grid cells (no torch).

`prepare` (trajectory masks, counts, start/goal cells), the dataset and the benchmark all use
these functions, so a trajectory occupies the same cells everywhere.

Cells come from sampling each segment at steps shorter than one cell along both axes, so
consecutive samples fall in the same or an 8-adjacent cell and the chain has no gaps; redundant
staircase corners (a cell whose two chain neighbours already touch, unless it holds a vertex) are
then removed so that a diagonal line is one cell wide. Cells outside the grid are dropped: a polyline that leaves and
re-enters the grid gives a chain that is gap-free within each in-grid run.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np

from lightning_trav.geo.grid import SceneGrid

_STEP = 0.999  # sample spacing (cells, major axis); any value < 1 keeps the chain 8-connected


def _chain_cells(rc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Dense cell chain (M, 2) int64 of a polyline in continuous (row, col) pixel coords, and vertex flags."""
    rc = rc[np.all(np.isfinite(rc), axis=1)]
    if len(rc) < 2:
        return np.floor(rc).astype(np.int64).reshape(-1, 2), np.ones(len(rc), bool)
    d = np.diff(rc, axis=0)
    n = np.maximum(np.ceil(np.abs(d).max(axis=1) / _STEP).astype(np.int64), 1)
    seg = np.repeat(np.arange(len(d)), n)
    # fraction along each segment: 0, 1/n, ..., (n-1)/n; the final vertex is appended below
    start = np.repeat(np.cumsum(n) - n, n)
    k = np.arange(n.sum()) - start
    pts = np.vstack([rc[seg] + d[seg] * (k / n[seg])[:, None], rc[-1:]])
    vertex = np.r_[k == 0, True]
    return np.floor(pts).astype(np.int64), vertex


def _dedupe(cells: np.ndarray, flags: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Drop consecutive repeats; a kept cell is flagged if any of its repeats was."""
    if len(cells) < 2:
        return cells, flags
    first = np.r_[True, np.any(cells[1:] != cells[:-1], axis=1)]
    starts = np.flatnonzero(first)
    return cells[starts], np.logical_or.reduceat(flags, starts)


def _thin(cells: np.ndarray, vertex: np.ndarray) -> np.ndarray:
    """Remove staircase corners: cell i goes when cells i-1 and i+1 already touch (never a vertex cell)."""
    cells, vertex = _dedupe(cells, vertex)
    while len(cells) >= 3:
        cheb = np.abs(cells[2:] - cells[:-2]).max(axis=1)
        cand = np.zeros(len(cells), bool)
        cand[1:-1] = (cheb <= 1) & ~vertex[1:-1]
        if not cand.any():
            break
        # in a run of consecutive candidates remove every other one: removing i and i+2 together
        # is safe (their neighbours stay), removing i and i+1 together could open a gap
        idx = np.flatnonzero(cand)
        run_start = np.r_[True, np.diff(idx) > 1]
        first = idx[run_start][np.cumsum(run_start) - 1]
        keep = np.ones(len(cells), bool)
        keep[idx[(idx - first) % 2 == 0]] = False
        cells, vertex = _dedupe(cells[keep], vertex[keep])
    return cells


def polyline_cells(grid: SceneGrid, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols) int64 of the dense 8-connected cell chain of a world polyline (N, 2), clipped to the grid."""
    xy = np.asarray(xy, dtype=np.float64)
    if xy.ndim != 2 or xy.shape[1] < 2:
        raise ValueError(f"polyline must be (N, 2), got shape {xy.shape}")
    row, col = grid.world_to_pixel(xy[:, 0], xy[:, 1])
    cells = _thin(*_chain_cells(np.column_stack([row, col])))
    cells = cells[grid.contains_cell(cells[:, 0], cells[:, 1])]
    return cells[:, 0].copy(), cells[:, 1].copy()


def trajectory_mask(grid: SceneGrid, xy: np.ndarray) -> np.ndarray:
    """uint8 (H, W) mask, 1 on the cells a world polyline passes through."""
    mask = np.zeros(grid.shape, np.uint8)
    rows, cols = polyline_cells(grid, xy)
    mask[rows, cols] = 1
    return mask


def _xy_of(traj: Any) -> np.ndarray:
    """The (N, 2) world coordinates of a Trajectory, a scene trajectory dict or a bare array."""
    if isinstance(traj, dict):
        return np.asarray(traj["xy"], dtype=np.float64)
    if hasattr(traj, "xy"):
        return np.asarray(traj.xy, dtype=np.float64)
    return np.asarray(traj, dtype=np.float64)


def trajectory_count(trajs: Iterable[Any], grid: SceneGrid) -> np.ndarray:
    """uint16 (H, W): number of distinct trajectories through each cell (saturates at 65535)."""
    count = np.zeros(grid.height * grid.width, np.int64)
    for traj in trajs:
        rows, cols = polyline_cells(grid, _xy_of(traj))
        if len(rows):
            # a trajectory that revisits a cell counts once there
            count[np.unique(rows * grid.width + cols)] += 1
    return np.minimum(count, np.iinfo(np.uint16).max).astype(np.uint16).reshape(grid.shape)


def endpoint_cells(grid: SceneGrid, xy: np.ndarray) -> tuple[tuple[int, int], tuple[int, int]]:
    """((row, col) of the start, (row, col) of the goal): first and last in-grid cells of the chain."""
    rows, cols = polyline_cells(grid, xy)
    if len(rows) == 0:
        raise ValueError("polyline does not touch the grid")
    return (int(rows[0]), int(cols[0])), (int(rows[-1]), int(cols[-1]))
