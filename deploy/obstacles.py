"""Obstacle disks burnt into a costmap: the cells a set of disks covers, vectorised (no torch).

A cell is hit by a disk of ``r`` cells centred on cell ``(r0, c0)`` when any part of it lies
within the radius: centre distance ``hypot(row - r0, col - c0) <= r + half a cell diagonal``.
:class:`deploy.replanner.Replanner` burns every obstacle (one or a million) through
:func:`disk_cells`, so a single obstacle and a whole PointCloud2 give the same cells.
"""

from __future__ import annotations

import math

import numpy as np

HALF_DIAGONAL = 0.5 * math.sqrt(2.0)  # a cell is hit when its nearest corner is within the radius
# Disks up to this reach (cells) share one table of offsets; wider ones (rare: a radius of tens of
# metres) are drawn one by one in a window clipped to the grid, so memory stays bounded.
TABLE_REACH = 32
BATCH_CELLS = 1 << 22  # (centre, offset) pairs expanded at once: bounds the temporary index arrays
DENSE = 16  # centres covering over 1/DENSE of the window: shifting the whole window beats listing cells


def _offsets(reach: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(drow, dcol, distance) of every offset within ``reach`` cells' window, nearest first."""
    k = math.ceil(reach)
    d = np.arange(-k, k + 1)
    dr, dc = (a.ravel() for a in np.meshgrid(d, d, indexing="ij"))
    dist = np.hypot(dr, dc)  # integer offsets, as a single disk measures them: the same floats
    order = np.argsort(dist, kind="stable")
    return dr[order], dc[order], dist[order]


def disk_cells(
    shape: tuple[int, int], rows: np.ndarray, cols: np.ndarray, radius_cells: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols) of the cells that disks of ``radius_cells`` centred on in-grid cells ``(rows, cols)`` hit.

    Args:
        shape: (height, width) of the grid.
        rows: centre row of each disk (inside the grid).
        cols: centre column of each disk (inside the grid).
        radius_cells: radius of each disk in cells (> 0).

    Returns:
        Row and column indices of every cell within some disk, each cell once.
    """
    rows, cols = np.asarray(rows, np.int64), np.asarray(cols, np.int64)
    reach = np.asarray(radius_cells, np.float64) + HALF_DIAGONAL
    if rows.size == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    # Work in the window the disks can reach, not the whole grid: one obstacle costs its own disk.
    k = math.ceil(float(reach.max()))
    h, w = shape
    r_lo, c_lo = max(0, int(rows.min()) - k), max(0, int(cols.min()) - k)
    r_hi, c_hi = min(h, int(rows.max()) + k + 1), min(w, int(cols.max()) + k + 1)
    mask = _disk_mask((r_hi - r_lo, c_hi - c_lo), rows - r_lo, cols - c_lo, reach)
    hit_r, hit_c = np.nonzero(mask)
    return hit_r + r_lo, hit_c + c_lo


def _disk_mask(shape: tuple[int, int], rows: np.ndarray, cols: np.ndarray, reach: np.ndarray) -> np.ndarray:
    """Boolean ``shape`` mask of the cells within ``reach`` (radius + half a diagonal) of a centre cell."""
    h, w = shape
    mask = np.zeros(shape, bool)
    wide = reach > TABLE_REACH
    for r0, c0, rc in zip(rows[wide].tolist(), cols[wide].tolist(), reach[wide].tolist()):
        k = math.ceil(rc)
        ra, rb, ca, cb = max(0, r0 - k), min(h, r0 + k + 1), max(0, c0 - k), min(w, c0 + k + 1)
        rr, cc = np.mgrid[ra:rb, ca:cb]
        mask[ra:rb, ca:cb] |= np.hypot(rr - r0, cc - c0) <= rc
    rows, cols, reach = rows[~wide], cols[~wide], reach[~wide]
    if rows.size == 0:
        return mask
    dr, dc, dist = _offsets(float(reach.max()))
    # Offsets sorted by distance: a disk's cells are a prefix of the table, n of them.
    n = np.searchsorted(dist, reach, side="right")
    # Down to one disk per centre cell, its widest (a narrower one on the same cell adds nothing):
    # a dense cloud of a million points becomes at most one disk per grid cell.
    widest = np.zeros(h * w, np.int64)
    np.maximum.at(widest, rows * w + cols, n)
    flat = np.flatnonzero(widest)
    n = widest[flat]
    r0, c0 = np.divmod(flat, w)
    for m in np.unique(n).tolist():
        rs, cs = r0[n == m], c0[n == m]
        if len(rs) * DENSE > h * w:  # dense: OR the centres shifted by each offset, a grid pass each
            centres = np.zeros(shape, bool)
            centres[rs, cs] = True
            for a, b in zip(dr[:m].tolist(), dc[:m].tolist()):  # mask[r + a, c + b] |= centres[r, c]
                mask[max(a, 0):h + min(a, 0), max(b, 0):w + min(b, 0)] |= (
                    centres[max(-a, 0):h - max(a, 0), max(-b, 0):w - max(b, 0)])
            continue
        step = max(1, BATCH_CELLS // m)  # sparse: the (centre, offset) cells, in bounded batches
        for i in range(0, len(rs), step):
            rr = rs[i:i + step, None] + dr[None, :m]
            cc = cs[i:i + step, None] + dc[None, :m]
            inside = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
            mask[rr[inside], cc[inside]] = True
    return mask
