"""The hidden true cost C = 1 - T in [0, 1]: what the world really costs a vehicle to cross.

Built from the same fields that render the imagery and the LiDAR, so it is learnable from them:
surface (way grade, grass, shrubs, forest floor), slope (lethal beyond ``LETHAL_SLOPE_DEG``),
and lethal cells (open water, pits, ditches, tree stems). Exactly 1.0 marks lethal cells.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import uniform_filter

from lightning_trav.synth.geometry import block_max, block_mean
from lightning_trav.synth.tracks import SURFACE_COST, Way
from lightning_trav.synth.vegetation import TRUNK, TRUNK_CLEARANCE, TX, TY, Vegetation

LETHAL_SLOPE_DEG = 30.0
SLOPE_SOFT_DEG = 30.0  # slope cost reaches ~0.9 here


def surface_cost(
    way_dist: np.ndarray, way_idx: np.ndarray, ways: list[Way], veg: Vegetation, stem_density: np.ndarray
) -> np.ndarray:
    """Per-pixel cost of the surface alone (base grid)."""
    c = 0.18 + 0.12 * (veg.grass_height / 0.9) + 0.04 * veg.dryness  # meadow: tall grass is slower
    shrub = veg.shrub_height > 0.3
    c = np.where(shrub, 0.42 + 0.1 * np.clip(veg.shrub_height / 2.5, 0, 1), c)
    c = np.where(veg.forest, np.maximum(c, 0.62 + 0.3 * np.clip(stem_density, 0, 1)), c)
    if ways:
        half = np.array([w.width / 2.0 for w in ways])[np.maximum(way_idx, 0)]
        sc = np.array([SURFACE_COST[w.surface_key] for w in ways])[np.maximum(way_idx, 0)]
        on = (way_idx >= 0) & (way_dist <= half)
        shoulder = (way_idx >= 0) & (way_dist > half) & (way_dist <= half + 0.75)
        c = np.where(on, sc, c)
        c = np.where(shoulder, np.minimum(c, 0.5 * (c + sc)), c)
    return c


def true_cost(
    height: np.ndarray,
    res: float,
    f: int,
    surface: np.ndarray,
    water: np.ndarray,
    pit_depth: np.ndarray,
    ditch_depth: np.ndarray,
    stems: np.ndarray,
) -> np.ndarray:
    """float32 cost on the f-times coarser truth grid; lethal (exactly 1) where impassable."""
    h = block_mean(height, f)
    gy, gx = np.gradient(h, res * f)
    slope = np.degrees(np.arctan(np.hypot(gx, gy)))
    c_slope = 0.9 * np.clip(slope / SLOPE_SOFT_DEG, 0, 1) ** 2
    c = 1.0 - (1.0 - block_mean(surface, f)) * (1.0 - c_slope)
    c = np.clip(c, 0.0, 0.97)
    lethal = (
        (block_mean(water.astype(np.float64), f) > 0.4)
        | (slope > LETHAL_SLOPE_DEG)
        | block_max(pit_depth > 0.5, f)
        | block_max(ditch_depth > 0.4, f)
        | block_max(stems, f)
    )
    c[lethal] = 1.0
    return c.astype(np.float32)


def stem_mask(veg: Vegetation, shape: tuple[int, int], res: float) -> np.ndarray:
    """Pixels within a vehicle's clearance of a tree stem."""
    m = np.zeros(shape, dtype=bool)
    if len(veg.trees) == 0:
        return m
    r = (veg.trees[:, TRUNK] + TRUNK_CLEARANCE)
    for x, y, rad in zip(veg.trees[:, TX], veg.trees[:, TY], r):
        k = int(np.ceil(rad / res))
        r0, c0 = int(y / res), int(x / res)
        ra, rb, ca, cb = max(r0 - k, 0), min(r0 + k + 1, shape[0]), max(c0 - k, 0), min(c0 + k + 1, shape[1])
        if ra >= rb or ca >= cb:
            continue
        yy, xx = (np.mgrid[ra:rb, ca:cb] + 0.5) * res
        m[ra:rb, ca:cb] |= np.hypot(xx - x, yy - y) <= max(rad, res * 0.5)
    return m


def stem_density(veg: Vegetation, shape: tuple[int, int], res: float, radius_m: float = 6.0) -> np.ndarray:
    """Stems per 100 m^2 around each pixel, / 4 (about 1 in dense forest)."""
    cnt = np.zeros(shape)
    if len(veg.trees):
        r = np.clip((veg.trees[:, TY] / res).astype(int), 0, shape[0] - 1)
        c = np.clip((veg.trees[:, TX] / res).astype(int), 0, shape[1] - 1)
        np.add.at(cnt, (r, c), 1.0)
    k = int(2 * radius_m / res) | 1
    dens = uniform_filter(cnt, size=k) * (k * k) / ((k * res) ** 2) * 100.0
    return dens / 4.0
