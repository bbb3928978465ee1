"""Ground points of an unclassified cloud: a simple morphological filter (SMRF, Pingel et al. 2013).

1. The lowest return per cell (cells of the scene grid), empty cells filled.
2. Progressive morphological opening with square windows of radius 1 .. ``window_m``: a cell
   the opening lowers by more than ``slope`` x radius is an object (crown, shrub, building),
   since terrain cannot rise that steeply over the window.
3. The provisional surface: the minimum surface on the other cells, interpolated under objects.
4. A point is ground when it lies within ``threshold_m`` + ``scaling`` x local slope of that
   surface (bilinear between cell centres).

Square windows keep every opening O(cells) (scipy's separable min / max filters) where discs
would cost O(cells x radius^2).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numba
import numpy as np
from scipy import ndimage

from lightning_trav.data.ground.surface import fill_holes
from lightning_trav.data.raw.lidar_raster import cell_ids
from lightning_trav.geo.grid import SceneGrid

FILTER_NAME = "smrf"


@dataclass(frozen=True)
class SmrfParams:
    """The filter's parameters (metres; slope as rise over run)."""

    window_m: float = 16.0  # largest object radius removed (a crown, a building's half width)
    slope: float = 0.2  # terrain steeper than this over a window is taken for an object
    threshold_m: float = 0.4  # vertical tolerance of a ground point about the surface
    scaling: float = 1.0  # extra tolerance per unit slope of the surface (m)

    def to_dict(self) -> dict:
        """JSON form (meta.json's ground record)."""
        return asdict(self)


@numba.njit(cache=True)
def _cell_min(cell, z, n_cells):  # pragma: no cover - numba
    out = np.full(n_cells, np.inf)
    for i in range(cell.shape[0]):
        c = cell[i]
        if c >= 0 and z[i] < out[c]:
            out[c] = z[i]
    return out


@numba.njit(cache=True)
def _near_surface(x, y, z, cell, surface, tol, x0, y0, res, height, width):  # pragma: no cover - numba
    """Points within their cell's ``tol`` of ``surface`` (bilinear between cell centres, clamped at the edge)."""
    out = np.zeros(x.shape[0], np.bool_)
    for i in range(x.shape[0]):
        c = cell[i]
        if c < 0:
            continue
        r = min(max((y0 - y[i]) / res - 0.5, 0.0), height - 1.0)
        q = min(max((x[i] - x0) / res - 0.5, 0.0), width - 1.0)
        r0 = min(int(r), max(height - 2, 0))
        q0 = min(int(q), max(width - 2, 0))
        r1 = min(r0 + 1, height - 1)
        q1 = min(q0 + 1, width - 1)
        tr = r - r0
        tq = q - q0
        top = surface[r0, q0] * (1.0 - tq) + surface[r0, q1] * tq
        bot = surface[r1, q0] * (1.0 - tq) + surface[r1, q1] * tq
        zs = top * (1.0 - tr) + bot * tr
        out[i] = abs(z[i] - zs) <= tol[c // width, c % width]
    return out


def smrf_ground(x: np.ndarray, y: np.ndarray, z: np.ndarray, grid: SceneGrid,
                params: SmrfParams = SmrfParams()) -> np.ndarray:
    """Boolean mask of the ground points among (x, y, z) in ``grid``'s CRS (points off the grid: False)."""
    H, W = grid.shape
    x = np.ascontiguousarray(x, np.float64)
    y = np.ascontiguousarray(y, np.float64)
    z = np.ascontiguousarray(z, np.float64)
    cell = cell_ids(x, y, grid.x0, grid.y0, grid.res, W, H)
    zmin = _cell_min(cell, z, H * W).reshape(H, W)
    known = np.isfinite(zmin)
    if not known.any():
        return np.zeros(x.shape[0], bool)
    last = fill_holes(zmin, known, iterations=0)
    obj = np.zeros((H, W), bool)
    for r in range(1, max(1, math.ceil(params.window_m / grid.res)) + 1):
        opened = ndimage.grey_opening(last, size=(2 * r + 1, 2 * r + 1), mode="nearest")
        obj |= (last - opened) > params.slope * r * grid.res
        last = opened
    surface = fill_holes(zmin, known & ~obj)
    gy, gx = np.gradient(surface, grid.res)
    tol = params.threshold_m + params.scaling * np.hypot(gx, gy)
    return _near_surface(x, y, z, cell, surface, tol, grid.x0, grid.y0, grid.res, H, W)
