"""Aerial LiDAR simulation: flight strips, Poisson pulse density, multiple returns, intensity.

Pulses arrive per 1 m cell as Poisson counts whose rate varies with strip overlap and the
scanner's along-track pattern. A pulse into a tree crown gives a canopy first return, maybe a
mid-crown return, an understory return and a last return from the ground through gaps; shrubs
give one or two; open ground and grass one; water mostly absorbs (specular) and the rest
returns weakly from the surface. Classes: 2 ground, 3/4/5 low/medium/high vegetation by height
above ground, 9 water. Intensity (uint16) follows surface reflectance, split between returns.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lightning_trav.synth.geometry import BilinearSampler

GROUND, LOW_VEG, MED_VEG, HIGH_VEG, WATER = 2, 3, 4, 5, 9
SWATH_M, LINE_SPACING_M, AIRCRAFT_MPS, MAX_SCAN_DEG = 220.0, 175.0, 60.0, 20.0  # ~20 % side overlap


@dataclass
class Points:
    """A point cloud in local metres (x east, y south) with LAS attributes."""

    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    intensity: np.ndarray
    return_number: np.ndarray
    number_of_returns: np.ndarray
    classification: np.ndarray
    scan_angle: np.ndarray
    point_source_id: np.ndarray
    gps_time: np.ndarray

    def __len__(self) -> int:
        return len(self.x)


def pulses(rng: np.random.Generator, size: float,
           density: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]:
    """Pulse positions (local m), their flight line, and its cross-track offset; strips N-S or E-W."""
    ns = bool(rng.random() < 0.5)
    n_lines = int(np.ceil((size + SWATH_M) / LINE_SPACING_M)) + 1
    first = -SWATH_M / 2 + rng.uniform(0, LINE_SPACING_M) - LINE_SPACING_M / 2
    centres = first + LINE_SPACING_M * np.arange(n_lines)
    cells = int(np.ceil(size))
    u = (np.arange(cells) + 0.5) * size / cells  # cross-track coordinate of cell centres
    cover = (np.abs(u[None, :] - centres[:, None]) <= SWATH_M / 2).sum(axis=0)
    rate_cross = cover / cover.mean()
    v = (np.arange(cells) + 0.5) * size / cells
    rate_along = 1 + 0.12 * np.sin(2 * np.pi * v / rng.uniform(5.0, 9.0) + rng.uniform(0, 6.3))
    lam = density * (size / cells) ** 2 * rate_along[:, None] * rate_cross[None, :]  # rows along, cols cross
    counts = rng.poisson(lam)
    ra, ca = np.nonzero(counts)
    k = counts[ra, ca]
    ra, ca = np.repeat(ra, k), np.repeat(ca, k)
    step = size / cells
    along = (ra + rng.random(len(ra))) * step
    cross = (ca + rng.random(len(ca))) * step
    # Each pulse belongs to one of the strips covering it.
    d = np.abs(cross[:, None] - centres[None, :])
    ok = d <= SWATH_M / 2
    pick = np.where(ok, rng.random(ok.shape), -1.0).argmax(axis=1)
    offset = cross - centres[pick]
    x, y = (cross, along) if ns else (along, cross)
    return x, y, pick.astype(np.int64), offset, ns


def simulate(
    rng: np.random.Generator,
    size: float,
    density: float,
    base_res: float,
    ground: np.ndarray,
    water_level: np.ndarray,
    reflectance: np.ndarray,
    shrub_height: np.ndarray,
    grass_height: np.ndarray,
    chm: np.ndarray,
    chm_res: float,
    conifer_at: np.ndarray,
) -> Points:
    """Simulate the survey over a scene from its base-grid fields and the fine canopy model."""
    x, y, line, offset, ns = pulses(rng, size, density)
    n = len(x)
    at = BilinearSampler(ground.shape, base_res, x, y)
    g = at(ground)
    wl = at(np.nan_to_num(water_level, nan=-1e4))
    on_water = wl > g - 0.01
    refl, sh, gr = at(reflectance), at(shrub_height), at(grass_height)
    c = BilinearSampler(chm.shape, chm_res, x, y)(chm)
    ci = (np.clip((y / chm_res).astype(np.int64), 0, chm.shape[0] - 1),
          np.clip((x / chm_res).astype(np.int64), 0, chm.shape[1] - 1))
    con = conifer_at[ci]  # -1 open, 0 broadleaf, 1 conifer
    tree = (c > 1.5) & (rng.random(n) < 0.94)  # a few pulses slip through the crown edge untouched
    shrub = ~tree & (sh > 0.3) & (rng.random(n) < 0.8)
    # Candidate returns per pulse: [canopy top, mid crown, understory, ground/water/surface].
    z = np.empty((n, 4))
    refl_r = np.empty((n, 4))
    have = np.zeros((n, 4), dtype=bool)
    have[:, 0] = tree
    z[:, 0] = g + np.maximum(c - rng.exponential(0.35, n), 1.0)
    refl_r[:, 0] = np.where(con > 0, 0.22, 0.3)
    have[:, 1] = tree & (rng.random(n) < 0.5)
    z[:, 1] = g + c * rng.uniform(0.35, 0.85, n)
    refl_r[:, 1] = 0.24
    have[:, 2] = (tree & (sh > 0.3) & (rng.random(n) < 0.4)) | shrub
    z[:, 2] = g + sh * rng.uniform(0.55, 1.0, n)
    refl_r[:, 2] = 0.26
    reach_ground = np.where(tree, rng.random(n) < 0.45, np.where(shrub, rng.random(n) < 0.5, True))
    water_kept = rng.random(n) < 0.35  # most pulses on water reflect away from the sensor
    have[:, 3] = reach_ground & (~on_water | water_kept)
    grass_z = gr * rng.uniform(0.0, 0.5, n) ** 2  # most grass returns hug the ground
    z[:, 3] = np.where(on_water, wl + rng.normal(0, 0.02, n), g + grass_z + rng.normal(0, 0.04, n))
    refl_r[:, 3] = np.where(on_water, 0.04, refl)
    keep = have.any(axis=1)
    have, z, refl_r = have[keep], z[keep], refl_r[keep]
    g, on_water, line_k, off_k = g[keep], on_water[keep], line[keep], offset[keep]
    xk, yk = x[keep], y[keep]
    nret = have.sum(axis=1)
    rnum = np.cumsum(have, axis=1)
    pi, slot = np.nonzero(have)
    m = len(pi)
    rn = rnum[pi, slot]
    nr = nret[pi]
    # Energy splits between returns; strips differ slightly in gain.
    gain = 1.0 + 0.05 * rng.standard_normal(int(line.max()) + 1 if len(line) else 1)
    inten = refl_r[pi, slot] * 52000.0 * gain[line_k[pi]] * 0.8 ** (rn - 1) / np.sqrt(nr)
    inten *= rng.lognormal(0.0, 0.12, m)
    zz = z[pi, slot]
    hag = zz - g[pi]
    cls = np.where(hag < 0.2, GROUND, np.where(hag < 1.0, LOW_VEG, np.where(hag < 3.0, MED_VEG, HIGH_VEG)))
    cls = np.where((slot == 3) & on_water[pi], WATER, cls).astype(np.uint8)
    # Later returns of a pulse lie slightly further along the beam; negligible at 20 deg: same x, y.
    px = np.clip(xk[pi] + rng.normal(0, 0.05, m), 0.0, size - 0.01)  # tiles are cut at their extent
    py = np.clip(yk[pi] + rng.normal(0, 0.05, m), 0.0, size - 0.01)
    along = (py if ns else px)
    t_line = line_k[pi] * 600.0 + along / AIRCRAFT_MPS  # strips 10 min apart
    scan = np.clip(off_k[pi] / (SWATH_M / 2) * MAX_SCAN_DEG, -MAX_SCAN_DEG, MAX_SCAN_DEG)
    order = np.lexsort((rn, t_line))

    def sel(a: np.ndarray) -> np.ndarray:
        return a[order]

    return Points(
        x=sel(px), y=sel(py), z=sel(zz),
        intensity=np.clip(sel(inten), 1, 65535).astype(np.uint16),
        return_number=sel(rn).astype(np.uint8), number_of_returns=sel(nr).astype(np.uint8),
        classification=sel(cls), scan_angle=sel(scan).astype(np.float32),
        point_source_id=(sel(line_k[pi]) + 1).astype(np.uint16), gps_time=sel(t_line),
    )
