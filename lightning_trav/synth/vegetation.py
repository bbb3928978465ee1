"""Vegetation: forest stands of individual trees (conifer cones, broadleaf domes), shrubs, grass."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lightning_trav.synth.noise import fbm, smooth_noise, to_unit

# Columns of Vegetation.trees.
TX, TY, TH, TR, TBASE, TCONIFER, TRUNK = range(7)
TRUNK_CLEARANCE = 0.6  # m beyond the stem a vehicle cannot pass (stem + branches + body)


@dataclass
class Vegetation:
    """Trees as rows (x, y, height, crown radius, crown base, conifer 0/1, trunk radius); fields on the base grid."""

    trees: np.ndarray  # (N, 7) local metres
    forest: np.ndarray  # bool stand mask
    shrub_height: np.ndarray  # m, 0 where none
    grass_height: np.ndarray  # m
    dryness: np.ndarray  # [0, 1] grass colour / reflectance variation

    def canopy_height(self, shape: tuple[int, int], res: float) -> tuple[np.ndarray, np.ndarray]:
        """Crown surface height above ground (max over trees) and the index of the top tree (-1)."""
        return stamp_crowns(self.trees, shape, res)


def crown_profile(r: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Height above ground of a crown at distance ``r`` from its stem (NaN outside the crown)."""
    rr = r / t[TR]
    z = np.where(
        t[TCONIFER] > 0.5,
        t[TH] - (t[TH] - t[TBASE]) * rr,  # cone
        t[TBASE] + (t[TH] - t[TBASE]) * np.sqrt(np.clip(1 - rr**2, 0, 1)),  # dome
    )
    return np.where(rr <= 1.0, z, np.nan)


def stamp_crowns(trees: np.ndarray, shape: tuple[int, int], res: float) -> tuple[np.ndarray, np.ndarray]:
    """Rasterise all crowns at ``res``: canopy surface height (0 where open) and top tree index."""
    chm = np.zeros(shape, dtype=np.float32)
    top = np.full(shape, -1, dtype=np.int32)
    for i, t in enumerate(trees):
        k = int(np.ceil(t[TR] / res)) + 1
        r0, c0 = int(t[TY] / res), int(t[TX] / res)
        ra, rb, ca, cb = max(r0 - k, 0), min(r0 + k + 1, shape[0]), max(c0 - k, 0), min(c0 + k + 1, shape[1])
        if ra >= rb or ca >= cb:
            continue
        yy, xx = (np.mgrid[ra:rb, ca:cb] + 0.5) * res
        z = crown_profile(np.hypot(xx - t[TX], yy - t[TY]), t)
        win = chm[ra:rb, ca:cb]
        better = np.nan_to_num(z, nan=-1.0) > win
        win[better] = z[better]
        top[ra:rb, ca:cb][better] = i
    return chm, top


def grow(
    rng: np.random.Generator, shape: tuple[int, int], res: float, clear: np.ndarray, wet: np.ndarray
) -> Vegetation:
    """Forest stands, scattered trees, shrub patches and grass, kept off ``clear`` (ways, water, pits)."""
    cover = rng.uniform(0.25, 0.45)
    stand = fbm(rng, shape, res, [90.0, 35.0, 12.0], [1.0, 0.5, 0.2])
    forest = (stand > np.quantile(stand, 1.0 - cover)) & ~clear
    conifer_share = rng.uniform(0.2, 0.8)
    kind_field = smooth_noise(rng, shape, res, 60.0)  # conifer and broadleaf stands cluster
    area = forest.sum() * res * res
    n_forest = rng.poisson(area / rng.uniform(22.0, 40.0))
    open_ = ~forest & ~clear
    n_open = rng.poisson(open_.sum() * res * res / 1500.0)
    idx = np.r_[rng.choice(np.flatnonzero(forest.ravel()), size=n_forest) if forest.any() else [],
                rng.choice(np.flatnonzero(open_.ravel()), size=n_open) if open_.any() else []].astype(np.int64)
    rows, cols = np.divmod(idx, shape[1])
    n = len(idx)
    x = (cols + rng.uniform(0, 1, n)) * res
    y = (rows + rng.uniform(0, 1, n)) * res
    con = (to_unit(kind_field[rows, cols]) + rng.uniform(-0.3, 0.3, n)) < conifer_share
    h = np.where(con, rng.uniform(12, 30, n), rng.uniform(8, 22, n))
    crown = np.where(con, 0.12, 0.2) * h * rng.uniform(0.8, 1.25, n) + 0.8
    base = h * np.where(con, rng.uniform(0.15, 0.4, n), rng.uniform(0.3, 0.55, n))
    trunk = 0.012 * h + rng.uniform(0.05, 0.15, n)
    trees = np.stack([x, y, h, crown, base, con.astype(float), trunk], axis=1)
    shrub_f = fbm(rng, shape, res, [25.0, 8.0], [1.0, 0.5])
    edge = np.abs(stand - np.quantile(stand, 1.0 - cover))  # shrubs gather at stand edges
    shrub_p = to_unit(shrub_f * 1.2 - edge * 2.0) * np.where(forest, 0.6, 1.0)
    shrubs = (shrub_p > 0.62) & ~clear
    shrub_h = np.where(shrubs, 0.5 + 2.2 * to_unit(smooth_noise(rng, shape, res, 6.0)), 0.0)
    dryness = to_unit(fbm(rng, shape, res, [50.0, 12.0], [1.0, 0.4]))
    grass = np.clip(0.08 + 0.6 * to_unit(smooth_noise(rng, shape, res, 20.0)) * (1 - 0.5 * dryness), 0.03, 0.9)
    grass = np.where(wet, grass + 0.2, grass)
    return Vegetation(trees, forest, shrub_h.astype(np.float32), grass.astype(np.float32), dryness.astype(np.float32))
