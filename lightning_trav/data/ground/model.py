"""The ground model of a scene on its LiDAR grid: DTM, vegetation height, canopy cover, ground terrain, water.

Which points are ground: the file's ASPRS classes 2 (ground) and 8 (model key points) when it
classifies ground (at least ``MIN_CLASSIFIED_SHARE`` of its points in those classes), else the
points the SMRF-style filter of ``ground_filter`` keeps. From them, per cell:

- ``dtm``: mean z of the cell's ground points (m, the LiDAR's vertical datum, as height.tif);
  cells without one are interpolated (``ground_surface.fill_holes``) and flagged in
  ``dtm_filled``. Cells outside the convex hull of the occupied cells are beyond the survey:
  NaN in every float raster (and 0 in ``dtm_filled``); an empty area inside it (a lake, a
  river) is filled.
- ``chm``: highest return minus dtm, >= 0 (0 in a cell without returns).
- ``canopy_cover``: share of the cell's first returns more than ``CANOPY_M`` above dtm.
- ``ground_slope``: Horn's slope (radians) of dtm over the vehicle's footprint (stencil
  neighbours ``step`` = round(footprint / (2 G_res)) >= 1 cells away).
- ``ground_step``: largest |dtm difference| to an 8-neighbour (m).
- ``ground_roughness``: RMS residual of dtm about its least-squares plane in 3x3 (m).
- ``water_evidence`` in [0, 1]: max(share of the cell's returns in class 9, void x low x flat).
  Water absorbs or mirrors away most pulses, so a lake is a hole or a thinning of the cloud:
  with ratio = first returns in the 3x3 neighbourhood / (9 x the scene's median first returns
  per occupied cell), void = clip((VOID_RATIO - ratio) / VOID_RATIO, 0, 1) (1 for no return,
  0 from VOID_RATIO of the usual density up: strip overlap and Poisson noise stay 0). low =
  dtm within ``LOW_M`` of the lowest ground-return cell within ``LOW_WINDOW_M`` (the window
  widens x3 until it holds one, so a large void is compared with its shore), flat =
  ground_slope below ``FLAT_RAD``. A void on a hilltop or a slope (a missing strip, a dark roof) is not water, nor
  are the partly covered cells along the survey's outline.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from scipy import ndimage

from lightning_trav.data.ground.filter import FILTER_NAME, SmrfParams, smrf_ground
from lightning_trav.data.ground.surface import (
    INTERPOLATION,
    fill_holes,
    horn_slope,
    max_step,
    outside_survey,
    plane_roughness,
)
from lightning_trav.data.raw.lidar import LidarPoints
from lightning_trav.data.raw.lidar_raster import cell_ids
from lightning_trav.geo.grid import SceneGrid

GROUND_CLASSES = (2, 8)  # ASPRS ground, model key points
WATER_CLASS = 9
# A file with fewer of its points in the ground classes does not classify ground (all 0 / 1, or
# a handful of stray labels): the filter decides instead.
MIN_CLASSIFIED_SHARE = 0.02
DEFAULT_FOOTPRINT_M = 2.0  # vehicle footprint over which ground_slope is measured
CANOPY_M = 2.0  # a first return this far above ground is canopy
LOW_M = 0.5  # water lies at most this far above the lowest ground around it
LOW_WINDOW_M = 15.0
FLAT_RAD = 0.06  # ~3.4 degrees: still water is level
VOID_RATIO = 0.6  # first returns (3x3) below this share of the scene's median per cell start to read as a void


@dataclass
class GroundModel:
    """The ground rasters (name -> (H, W)) and the meta.json ``ground`` record."""

    rasters: dict[str, np.ndarray]
    info: dict


@numba.njit(cache=True)
def _cell_sums(cell, z, ground, first, water, n_cells):  # pragma: no cover - numba
    """Per cell: returns, ground returns, their z sum, highest z, first returns, water returns."""
    count = np.zeros(n_cells, np.int32)
    gcount = np.zeros(n_cells, np.int32)
    gsum = np.zeros(n_cells, np.float64)
    zmax = np.full(n_cells, -np.inf)
    nfirst = np.zeros(n_cells, np.int32)
    nwater = np.zeros(n_cells, np.int32)
    for i in range(cell.shape[0]):
        c = cell[i]
        if c < 0:
            continue
        count[c] += 1
        if z[i] > zmax[c]:
            zmax[c] = z[i]
        if ground[i]:
            gcount[c] += 1
            gsum[c] += z[i]
        if first[i]:
            nfirst[c] += 1
        if water[i]:
            nwater[c] += 1
    return count, gcount, gsum, zmax, nfirst, nwater


@numba.njit(cache=True)
def _first_above(cell, z, first, surface, height, n_cells):  # pragma: no cover - numba
    """First returns per cell more than ``height`` above the cell's ``surface`` value."""
    out = np.zeros(n_cells, np.int32)
    for i in range(cell.shape[0]):
        c = cell[i]
        if c >= 0 and first[i] and z[i] - surface[c] > height:
            out[c] += 1
    return out


def classifies_ground(classification: np.ndarray | None) -> tuple[bool, float]:
    """Whether the classes mark ground (share in GROUND_CLASSES >= MIN_CLASSIFIED_SHARE), and that share."""
    if classification is None or classification.size == 0:
        return False, 0.0
    share = float(np.isin(classification, GROUND_CLASSES).mean())
    return share >= MIN_CLASSIFIED_SHARE, share


def footprint_step(footprint_m: float, res: float) -> int:
    """Horn stencil offset in cells so that the stencil spans about ``footprint_m``."""
    return max(1, round(footprint_m / (2.0 * res)))


def ground_rasters(x: np.ndarray, y: np.ndarray, z: np.ndarray, is_ground: np.ndarray, first: np.ndarray,
                   is_water: np.ndarray, grid: SceneGrid, footprint_m: float = DEFAULT_FOOTPRINT_M
                   ) -> tuple[dict[str, np.ndarray], dict]:
    """The ground rasters on ``grid`` from points (grid CRS, metres) and their ground / first / water flags.

    Returns the rasters (float32, ``dtm_filled`` uint8) and figures for meta.json: the share of
    in-survey cells filled, the share of points that are ground, the Horn step.
    """
    H, W = grid.shape
    n = H * W
    x = np.ascontiguousarray(x, np.float64)
    y = np.ascontiguousarray(y, np.float64)
    z = np.ascontiguousarray(z, np.float64)
    cell = cell_ids(x, y, grid.x0, grid.y0, grid.res, W, H)
    g = np.ascontiguousarray(is_ground, bool)
    f = np.ascontiguousarray(first, bool)
    wtr = np.ascontiguousarray(is_water, bool)
    count, gcount, gsum, zmax, nfirst, nwater = _cell_sums(cell, z, g, f, wtr, n)
    shape = (H, W)
    outside = outside_survey((count > 0).reshape(shape))
    has_ground = (gcount > 0).reshape(shape)
    dtm_raw = np.where(gcount > 0, gsum / np.maximum(gcount, 1), np.nan).reshape(shape)
    full = fill_holes(dtm_raw, has_ground)  # everywhere, so slope and step see ground up to the edge
    if not has_ground.any():
        full = np.full(shape, np.nan)
    above = _first_above(cell, z, f, np.ascontiguousarray(full.ravel()), CANOPY_M, n).reshape(shape)
    count, nfirst, nwater = (a.reshape(shape) for a in (count, nfirst, nwater))
    zmax = zmax.reshape(shape)
    chm = np.where(count > 0, np.maximum(zmax - full, 0.0), 0.0)
    cover = np.where(nfirst > 0, above / np.maximum(nfirst, 1), 0.0)
    step = footprint_step(footprint_m, grid.res)
    slope = horn_slope(full, grid.res, step)
    water = _water_evidence(full, has_ground, slope, count, nfirst, nwater, outside, grid.res)
    out = {
        "dtm": full, "chm": chm, "canopy_cover": cover, "ground_slope": slope, "ground_step": max_step(full),
        "ground_roughness": plane_roughness(full), "water_evidence": water,
    }
    for k, a in out.items():
        a = a.astype(np.float32)
        a[outside] = np.nan
        out[k] = a
    out["dtm_filled"] = (~has_ground & ~outside).astype(np.uint8)
    inside = int((~outside).sum())
    info = {
        "filled_share": round(float(out["dtm_filled"].sum() / max(inside, 1)), 4),
        "ground_share": round(float(g[cell >= 0].mean()) if (cell >= 0).any() else 0.0, 4),
        "footprint_m": float(footprint_m),
        "slope_step_cells": step,
        "interpolation": INTERPOLATION,
        "roughness": "rms residual of dtm about its least-squares plane in 3x3",
    }
    return out, info


def _low(dtm: np.ndarray, known: np.ndarray, res: float) -> np.ndarray:
    """Cells within LOW_M of the lowest ground return cell around them (LOW_WINDOW_M, x3 until one is found).

    Only cells with ground returns count as "around": inside a large void the interpolated
    surface is its own minimum, so the window widens until it reaches real ground.
    """
    big = np.where(known, dtm, np.inf)
    out = np.zeros(dtm.shape, bool)
    todo = np.ones(dtm.shape, bool)
    span = LOW_WINDOW_M
    for _ in range(4):
        m = ndimage.minimum_filter(big, size=max(3, 2 * round(span / (2 * res)) + 1), mode="nearest")
        found = todo & np.isfinite(m)
        out[found] = dtm[found] - m[found] <= LOW_M
        todo &= ~found
        if not todo.any():
            break
        span *= 3.0
    return out


def _water_evidence(dtm: np.ndarray, known: np.ndarray, slope: np.ndarray, count: np.ndarray, nfirst: np.ndarray,
                    nwater: np.ndarray, outside: np.ndarray, res: float) -> np.ndarray:
    """Class-9 share, or pulse voids over low flat ground (see the module docstring)."""
    share9 = np.where(count > 0, nwater / np.maximum(count, 1), 0.0)
    occupied = nfirst[nfirst > 0]
    expected = float(np.median(occupied)) if occupied.size else 0.0
    if expected > 0:
        # 3x3 sums: a single cell's Poisson count would make speckle of flat open ground
        ratio = ndimage.uniform_filter(nfirst.astype(np.float64), 3, mode="nearest") / expected
        void = np.clip((VOID_RATIO - ratio) / VOID_RATIO, 0.0, 1.0)
    else:
        void = np.zeros(dtm.shape)
    flat = slope <= FLAT_RAD
    # the survey's outline cuts its edge cells: their few pulses are no void (the grid's edge is no outline)
    edge = ~ndimage.binary_erosion(~outside, np.ones((3, 3), bool), border_value=1)
    ev = np.maximum(share9, void * (_low(dtm, known, res) & flat & ~edge))
    ev[outside] = 0.0
    return ev


def ground_model(pts: LidarPoints, grid: SceneGrid, footprint_m: float = DEFAULT_FOOTPRINT_M,
                 params: SmrfParams = SmrfParams()) -> GroundModel:
    """The scene's ground rasters and meta.json record: from the classes when the file has them, else the filter."""
    n = pts.n_points
    cls = pts.classification if pts.classification is not None else np.zeros(n, np.uint8)
    first = pts.first_return if pts.first_return is not None else np.ones(n, bool)
    classified, class_share = classifies_ground(pts.classification)
    if classified:
        is_ground = np.isin(cls, GROUND_CLASSES)
        how: dict = {"source": "classes", "classes": list(GROUND_CLASSES)}
    else:
        is_ground = smrf_ground(pts.x, pts.y, pts.z, grid, params)
        how = {"source": "filter", "filter": FILTER_NAME, "params": params.to_dict()}
    rasters, figures = ground_rasters(pts.x, pts.y, pts.z, is_ground, first, cls == WATER_CLASS, grid, footprint_m)
    info = {**how, **figures, "classified_share": round(class_share, 4), "min_classified_share": MIN_CLASSIFIED_SHARE}
    return GroundModel(rasters, info)
