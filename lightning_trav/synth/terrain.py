"""Terrain: fBm relief with hills and a regional tilt, slope, and negative obstacles (pits)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lightning_trav.synth.noise import fbm


def base_height(rng: np.random.Generator, shape: tuple[int, int], res: float) -> np.ndarray:
    """Ground elevation (m): rolling fBm relief + a few gaussian hills/hollows + a tilt."""
    relief = rng.uniform(2.5, 7.0)
    h = relief * fbm(rng, shape, res, [160.0, 70.0, 30.0], [1.0, 0.45, 0.18])
    h += 0.06 * fbm(rng, shape, res, [4.0, 1.5], [1.0, 0.5])  # micro-roughness LiDAR sees
    yy, xx = (np.mgrid[0 : shape[0], 0 : shape[1]] + 0.5) * res
    for _ in range(int(rng.integers(1, 4))):
        cy, cx = rng.uniform(0, shape[0] * res), rng.uniform(0, shape[1] * res)
        sig = rng.uniform(25.0, 55.0)
        h += rng.uniform(-5.0, 9.0) * np.exp(-((yy - cy) ** 2 + (xx - cx) ** 2) / (2 * sig * sig))
    ang = rng.uniform(0, 2 * np.pi)
    h += rng.uniform(0.0, 0.03) * (np.cos(ang) * xx + np.sin(ang) * yy)
    return h + rng.uniform(80.0, 450.0)


def slope_deg(height: np.ndarray, res: float) -> np.ndarray:
    """Slope angle in degrees from central differences."""
    gy, gx = np.gradient(height, res)
    return np.degrees(np.arctan(np.hypot(gx, gy)))


@dataclass
class Pit:
    """A negative obstacle: a steep-walled hole (local metres, east/south)."""

    x: float
    y: float
    radius: float
    depth: float
    aspect: float
    angle: float

    def to_dict(self) -> dict:
        """JSON form."""
        return {k: round(float(v), 3) for k, v in self.__dict__.items()}


def carve_pits(
    rng: np.random.Generator, height: np.ndarray, res: float, keep_out: np.ndarray, n: int
) -> tuple[list[Pit], np.ndarray]:
    """Dig ``n`` pits where ``keep_out`` is False; returns the pits and a depth-below-rim raster."""
    shape = height.shape
    depth_map = np.zeros(shape)
    pits: list[Pit] = []
    free = np.flatnonzero(~keep_out.ravel())
    for _ in range(n * 10):
        if len(pits) >= n or free.size == 0:
            break
        i = int(free[rng.integers(free.size)])
        r0, c0 = divmod(i, shape[1])
        radius = float(rng.uniform(2.5, 7.0))
        half = int((radius * 1.8 + 2) / res)
        ra, rb = max(r0 - half, 0), min(r0 + half + 1, shape[0])
        ca, cb = max(c0 - half, 0), min(c0 + half + 1, shape[1])
        if keep_out[ra:rb, ca:cb].any():
            continue
        pit = Pit((c0 + 0.5) * res, (r0 + 0.5) * res, radius, float(rng.uniform(1.3, 3.0)),
                  float(rng.uniform(1.0, 1.6)), float(rng.uniform(0, np.pi)))
        yy, xx = (np.mgrid[ra:rb, ca:cb] + 0.5) * res
        dx, dy = xx - pit.x, yy - pit.y
        ca_, sa = np.cos(pit.angle), np.sin(pit.angle)
        u, v = (dx * ca_ + dy * sa) / pit.aspect, -dx * sa + dy * ca_
        r = np.hypot(u, v)
        theta = np.arctan2(v, u)
        edge = radius * (1 + 0.12 * np.sin(3 * theta + rng.uniform(0, 6.3))
                         + 0.06 * np.sin(5 * theta + rng.uniform(0, 6.3)))
        wall = rng.uniform(0.35, 0.8)  # horizontal run of the wall: 1.3-3 m deep over < 1 m = steep
        d = pit.depth * np.clip((edge - r) / wall, 0.0, 1.0)
        rim = 0.25 * np.clip(1.0 - np.abs(r - edge - 1.0) / 1.0, 0.0, 1.0) * (r > edge)  # spoil heap
        height[ra:rb, ca:cb] += rim - d
        depth_map[ra:rb, ca:cb] = np.maximum(depth_map[ra:rb, ca:cb], d)
        pits.append(pit)
    return pits, depth_map
