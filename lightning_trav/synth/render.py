"""RGB orthophoto rendering, consistent with the truth.

Bare soil on tracks, gravel on the road, meadow greens and dry patches, shrub blotches,
sunlit/shaded tree crowns with cast shadows, dark water, damp ditches, raw soil in pits,
hillshade from the terrain, sensor blur and noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter

from lightning_trav.synth.geometry import nearest_line, upsample_to
from lightning_trav.synth.noise import smooth_noise, to_unit
from lightning_trav.synth.tracks import Way
from lightning_trav.synth.vegetation import TBASE, TCONIFER, TH, TR, TX, TY

# Reference colours (sRGB, 0-255).
GRASS_GREEN = np.array([78, 108, 50.0])
GRASS_DRY = np.array([140, 138, 84.0])
SHRUB = np.array([50, 74, 36.0])
FOREST_FLOOR = np.array([74, 78, 52.0])
DITCH = np.array([58, 84, 46.0])
SOIL = np.array([168, 138, 104.0])
GRAVEL = np.array([172, 164, 150.0])
PATH = np.array([146, 128, 100.0])
PIT = np.array([122, 102, 80.0])
WATER = np.array([36, 50, 56.0])
CONIFER = np.array([36, 60, 40.0])
BROADLEAF = np.array([64, 96, 46.0])


@dataclass
class Sun:
    """Sun direction: azimuth clockwise from north, elevation above the horizon (degrees)."""

    azimuth: float
    elevation: float

    def towards(self) -> np.ndarray:
        """Unit vector pointing to the sun in local (east, south, up)."""
        az, el = np.radians(self.azimuth), np.radians(self.elevation)
        return np.array([np.sin(az) * np.cos(el), -np.cos(az) * np.cos(el), np.sin(el)])


def _lambert(z: np.ndarray, res: float, sun: Sun) -> np.ndarray:
    """cos(incidence) of a surface given by heights ``z`` (rows go south)."""
    gs, ge = np.gradient(z, res)  # d/dsouth, d/deast
    n = np.stack([-ge, -gs, np.ones_like(z)])
    n /= np.linalg.norm(n, axis=0)
    return np.clip(np.tensordot(sun.towards(), n, axes=1), 0.0, 1.0)


def _blend(img: np.ndarray, colour: np.ndarray, alpha: np.ndarray) -> None:
    a = np.clip(alpha, 0.0, 1.0)[..., None]
    img *= 1 - a
    img += a * colour


def _shadows(trees: np.ndarray, shape: tuple[int, int], res: float, sun: Sun) -> np.ndarray:
    """Ground pixels in the shadow of a tree crown (each crown's disc cast at its mid height)."""
    sh = np.zeros(shape, dtype=bool)
    d = -sun.towards()[:2] / np.tan(np.radians(sun.elevation))  # ground offset per metre of height
    for t in trees:
        zc = 0.5 * (t[TH] + t[TBASE])
        cx, cy = t[TX] + d[0] * zc, t[TY] + d[1] * zc
        ex = abs(d[0]) * 0.5 * (t[TH] - t[TBASE])  # crowns have depth: the shadow stretches
        ey = abs(d[1]) * 0.5 * (t[TH] - t[TBASE])
        rx, ry = t[TR] + ex, t[TR] + ey
        ra, rb = max(int((cy - ry) / res), 0), min(int((cy + ry) / res) + 2, shape[0])
        ca, cb = max(int((cx - rx) / res), 0), min(int((cx + rx) / res) + 2, shape[1])
        if ra >= rb or ca >= cb:
            continue
        yy, xx = (np.mgrid[ra:rb, ca:cb] + 0.5) * res
        sh[ra:rb, ca:cb] |= ((xx - cx) / rx) ** 2 + ((yy - cy) / ry) ** 2 <= 1.0
    # The stems' own narrow shadows are below the imagery's resolution: ignored.
    return sh


def render_rgb(
    rng: np.random.Generator,
    fields: dict[str, np.ndarray],
    base_res: float,
    ways: list[Way],
    trees: np.ndarray,
    chm: np.ndarray,
    top_tree: np.ndarray,
    img_res: float,
    sun: Sun,
) -> np.ndarray:
    """uint8 (3, H, W) orthophoto at ``img_res`` from the base-grid ``fields`` and the fine CHM.

    ``fields``: height, water (float 0/1), ditch_depth, pit_depth, shrub_height, dryness,
    forest (float 0/1), grass_height.
    """
    shape = chm.shape
    up = {k: upsample_to(v.astype(np.float64), base_res, shape, img_res) for k, v in fields.items()}

    def tex(scale: float) -> np.ndarray:
        return smooth_noise(rng, shape, img_res, scale)

    dry = np.clip(up["dryness"] + 0.15 * tex(3.0), 0, 1)
    img = GRASS_GREEN * (1 - dry[..., None]) + GRASS_DRY * dry[..., None]
    img *= (1 + 0.07 * tex(1.0) + 0.05 * rng.standard_normal(shape))[..., None]  # tufts
    _blend(img, FOREST_FLOOR, up["forest"] * 0.8)
    shrub = np.clip((up["shrub_height"] - 0.2) / 0.4, 0, 1) * to_unit(2.5 * tex(0.8) + 1.5)
    _blend(img, SHRUB * (1 + 0.15 * tex(0.6))[..., None], shrub)
    _blend(img, DITCH, np.clip(up["ditch_depth"] / 0.2, 0, 1))
    if ways:
        dist, idx = nearest_line([w.xy for w in ways], shape, img_res)
        safe = np.maximum(idx, 0)
        half = np.array([w.width / 2 for w in ways])[safe]
        alpha = np.clip((half + 0.3 - dist) / 0.6, 0, 1) * (idx >= 0)
        grade = np.array([int(w.tracktype[-1]) if w.tracktype else (0 if w.kind == "road" else 9) for w in ways])[safe]
        colour = np.where((grade <= 1)[..., None], GRAVEL, np.where((grade == 9)[..., None], PATH, SOIL))
        colour = colour * (1 + 0.08 * tex(0.5) + 0.04 * rng.standard_normal(shape))[..., None]
        worn = (grade >= 4) & (grade < 9)
        rut = worn & (np.abs(dist - 0.85) < 0.3)
        colour[rut] *= 0.82  # wheel ruts: compacted, damp
        alpha = np.where(worn & (dist < 0.45), alpha * 0.35, alpha)  # grass strip between ruts
        alpha = np.where(grade == 5, alpha * 0.75, alpha)  # faint tracks: half grown over
        _blend(img, colour, alpha)
    pit = np.clip(up["pit_depth"] / 0.3, 0, 1)
    _blend(img, PIT * (1 - 0.25 * np.clip(up["pit_depth"] / 3.0, 0, 1))[..., None], pit)
    img *= (0.55 + 0.55 * _lambert(up["height"], img_res, sun) / max(sun.towards()[2], 1e-3) * 0.82)[..., None]
    shadow = _shadows(trees, shape, img_res, sun)
    img[shadow] *= 0.55
    water = np.clip((up["water"] - 0.3) / 0.4, 0, 1)
    _blend(img, WATER * (1 + 0.05 * tex(4.0))[..., None], water)
    crown = top_tree >= 0
    if crown.any():
        tid = np.maximum(top_tree, 0)
        tone = rng.uniform(0.8, 1.2, size=len(trees))
        base = np.where((trees[:, TCONIFER] > 0.5)[:, None], CONIFER, BROADLEAF) * tone[:, None]
        light = 0.45 + 0.85 * _lambert(gaussian_filter(chm.astype(np.float64), 0.7), img_res, sun)
        leaf = 1 + 0.18 * tex(0.6) + 0.06 * rng.standard_normal(shape)
        img[crown] = base[tid[crown]] * (light * leaf)[crown][:, None]
    gain = rng.uniform(0.93, 1.07, size=3)
    img = img * gain + rng.uniform(0, 8)  # acquisition: white balance and haze differ per flight
    img = np.stack([gaussian_filter(img[..., k], 0.6) for k in range(3)])  # optics / resampling blur
    img += rng.standard_normal(img.shape) * 1.5
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)
