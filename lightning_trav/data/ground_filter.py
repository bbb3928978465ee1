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

from lightning_trav.data.ground_surface import fill_holes
from lightning_trav.data.lidar_raster import cell_ids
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


def _bilinear(surface: np.ndarray, grid: SceneGrid, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``surface`` (values at cell centres) at world points, clamped at the edge cells."""
    row, col = grid.world_to_pixel(x, y)
    r = np.clip(row - 0.5, 0.0, grid.height - 1.0)
    c = np.clip(col - 0.5, 0.0, grid.width - 1.0)
    r0 = np.minimum(r.astype(np.int64), max(grid.height - 2, 0))
    c0 = np.minimum(c.astype(np.int64), max(grid.width - 2, 0))
    r1 = np.minimum(r0 + 1, grid.height - 1)
    c1 = np.minimum(c0 + 1, grid.width - 1)
    tr, tc = r - r0, c - c0
    top = surface[r0, c0] * (1 - tc) + surface[r0, c1] * tc
    bot = surface[r1, c0] * (1 - tc) + surface[r1, c1] * tc
    return top * (1 - tr) + bot * tr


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
    zs = _bilinear(surface, grid, x, y)
    r, c = grid.world_to_cell(x, y)
    on = cell >= 0
    ok = np.zeros(x.shape[0], bool)
    ok[on] = np.abs(z[on] - zs[on]) <= tol[r[on], c[on]]
    return ok
