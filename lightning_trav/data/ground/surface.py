"""Raster operations on a ground surface: hole filling, Horn slope, 8-neighbour step, 3x3 roughness.

All take and return (H, W) arrays on one grid; they expect a surface with no NaN inside (fill it
first with ``fill_holes``) and treat the grid edge by repeating the edge cells, so a border cell
sees no step or slope across the edge.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

RELAX_ITERATIONS = 32  # Jacobi sweeps smoothing a nearest-neighbour fill (reach ~sqrt(32) ~ 6 cells)
INTERPOLATION = f"nearest+laplace{RELAX_ITERATIONS}"  # what meta.json records


def fill_holes(values: np.ndarray, known: np.ndarray, iterations: int = RELAX_ITERATIONS) -> np.ndarray:
    """float64 ``values`` with the cells where ``known`` is False interpolated from the known ones.

    Nearest-neighbour first (every cell gets the value of its closest known cell, so large voids
    are filled), then ``iterations`` Jacobi sweeps of the 4-neighbour mean on the unknown cells
    only: small holes (a crown without a ground return) become a smooth membrane between their
    rims instead of Voronoi steps that would read as ground steps. Known cells never change.
    """
    known = np.asarray(known, bool)
    v = np.asarray(values, np.float64)
    if not known.any():
        return np.full(v.shape, np.nan)
    if known.all():
        return v.copy()
    idx = ndimage.distance_transform_edt(~known, return_distances=False, return_indices=True)
    out = v[idx[0], idx[1]]
    if iterations <= 0:
        return out
    # the sweeps touch only the holes and their 4 neighbours (clamped at the edge): O(holes) each
    H, W = out.shape
    hr, hc = np.nonzero(~known)
    at = hr * W + hc
    nb = [np.maximum(hr - 1, 0) * W + hc, np.minimum(hr + 1, H - 1) * W + hc,
          hr * W + np.maximum(hc - 1, 0), hr * W + np.minimum(hc + 1, W - 1)]
    flat = out.ravel()
    for _ in range(iterations):
        flat[at] = 0.25 * (flat[nb[0]] + flat[nb[1]] + flat[nb[2]] + flat[nb[3]])
    return out


def _shift(p: np.ndarray, k: int, dr: int, dc: int) -> np.ndarray:
    """View of the ``k``-padded array ``p`` shifted by (dr, dc) * k cells, cropped to the original shape."""
    h, w = p.shape[0] - 2 * k, p.shape[1] - 2 * k
    r0, c0 = k + dr * k, k + dc * k
    return p[r0:r0 + h, c0:c0 + w]


def horn_slope(dem: np.ndarray, res: float, step: int = 1) -> np.ndarray:
    """Slope in radians by Horn's 3x3 weighted differences with neighbours ``step`` cells away.

    The stencil spans ``2 * step * res`` metres: ``step`` sets the baseline (the vehicle's
    footprint) over which the ground's inclination is measured, so a single noisy cell does not
    tilt a footprint-sized plane.
    """
    k = max(1, int(step))
    p = np.pad(np.asarray(dem, np.float64), k, mode="edge")

    def s(dr: int, dc: int) -> np.ndarray:
        return _shift(p, k, dr, dc)

    dzdx = ((s(-1, 1) + 2 * s(0, 1) + s(1, 1)) - (s(-1, -1) + 2 * s(0, -1) + s(1, -1))) / (8 * k * res)
    dzdy = ((s(1, -1) + 2 * s(1, 0) + s(1, 1)) - (s(-1, -1) + 2 * s(-1, 0) + s(-1, 1))) / (8 * k * res)
    return np.arctan(np.hypot(dzdx, dzdy)).astype(np.float32)


def max_step(dem: np.ndarray) -> np.ndarray:
    """Largest |difference| between a cell and any of its 8 neighbours (m)."""
    p = np.pad(np.asarray(dem, np.float64), 1, mode="edge")
    out = np.zeros(dem.shape, np.float64)
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            if dr or dc:
                np.maximum(out, np.abs(_shift(p, 1, dr, dc) - dem), out=out)
    return out.astype(np.float32)


def plane_roughness(dem: np.ndarray) -> np.ndarray:
    """RMS residual (m) of the 3x3 neighbourhood about its least-squares plane.

    Over a 3x3 window the constant, x and y basis functions are orthogonal, so the residual
    sum of squares is sum(z^2) - 9 mean^2 - 6 b^2 - 6 c^2 with b, c the plane's x and y
    coefficients: a tilted plane has zero roughness, a pit or a rut does not. Computed about
    the centre cell's value (float64) so elevations of thousands of metres lose no precision.
    """
    dem = np.asarray(dem, np.float64)
    p = np.pad(dem, 1, mode="edge")
    s1 = np.zeros(dem.shape)
    s2 = np.zeros(dem.shape)
    bx = np.zeros(dem.shape)
    by = np.zeros(dem.shape)
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            d = _shift(p, 1, dr, dc) - dem
            s1 += d
            s2 += d * d
            bx += dc * d
            by += dr * d
    rss = s2 - s1 * s1 / 9.0 - bx * bx / 6.0 - by * by / 6.0
    return np.sqrt(np.maximum(rss, 0.0) / 9.0).astype(np.float32)


def outside_survey(occupied: np.ndarray) -> np.ndarray:
    """Cells beyond the survey: centres outside the convex hull of the occupied cells.

    Empty cells inside the hull are voids within the survey (water rarely returns a pulse: a
    river crossing the scene's edge leaves empty cells connected to the edge, still inside);
    the grid's corners beyond a rotated or irregular survey's outline are not. A concave
    outline's notch counts as inside. Colinear occupied cells (no 2-D hull): every empty cell
    is outside.
    """
    from scipy.spatial import ConvexHull, QhullError

    occupied = np.asarray(occupied, bool)
    H, W = occupied.shape
    rows = np.flatnonzero(occupied.any(axis=1))
    if rows.size == 0:
        return np.ones((H, W), bool)
    left = occupied[rows].argmax(axis=1)
    right = W - 1 - occupied[rows, ::-1].argmax(axis=1)
    # the outer corners of each row's first and last occupied cell (x = col, y = row, cell units)
    pts = np.concatenate([np.stack([left, rows], 1), np.stack([left, rows + 1], 1),
                          np.stack([right + 1, rows], 1), np.stack([right + 1, rows + 1], 1)]).astype(np.float64)
    try:
        eq = ConvexHull(pts).equations  # a x + b y + c <= 0 inside
    except QhullError:
        return ~occupied
    yc = np.arange(H) + 0.5
    lo = np.full(H, -np.inf)
    hi = np.full(H, np.inf)
    tol = 1e-9
    for a, b, c in eq:
        rhs = -(b * yc + c)
        if a > tol:
            hi = np.minimum(hi, rhs / a)
        elif a < -tol:
            lo = np.maximum(lo, rhs / a)
        else:
            hi[rhs < -tol] = -np.inf  # a horizontal edge: rows beyond it are outside
    xc = np.arange(W) + 0.5
    inside = (xc[None, :] >= lo[:, None] - tol) & (xc[None, :] <= hi[:, None] + tol)
    return ~(inside | occupied)
