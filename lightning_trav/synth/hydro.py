"""Water and drainage: a meandering stream in a valley, lakes with flat surfaces, dry ditches."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lightning_trav.geo.polyline import resample_by_arclength
from lightning_trav.synth.geometry import nearest_line, offset_polyline, smooth_walk


@dataclass
class Waterway:
    """A stream or ditch centreline (local metres) with its cross-section."""

    kind: str  # "stream" | "ditch"
    xy: np.ndarray
    width: float  # top width of the channel
    depth: float
    wet: bool  # holds water (LiDAR class 9, lethal)
    mapped: bool = False  # present in OSM


@dataclass
class Lake:
    """A standing water body: polygon ring (local metres) and surface elevation."""

    ring: np.ndarray
    level: float
    mapped: bool = False


@dataclass
class Hydro:
    """All water features of a scene and the rasters they produce at the base resolution."""

    streams: list[Waterway] = field(default_factory=list)
    ditches: list[Waterway] = field(default_factory=list)
    lakes: list[Lake] = field(default_factory=list)
    water: np.ndarray | None = None  # bool, open water surface
    channel_depth: np.ndarray | None = None  # m carved below the pre-carve ground (streams)
    ditch_depth: np.ndarray | None = None


def _inside_box(xy: np.ndarray, size: float, margin: float) -> np.ndarray:
    return (xy[:, 0] > -margin) & (xy[:, 0] < size + margin) & (xy[:, 1] > -margin) & (xy[:, 1] < size + margin)


def stream_line(rng: np.random.Generator, size: float) -> np.ndarray:
    """A meandering line entering on one side of the scene and leaving on another."""
    side = int(rng.integers(4))
    t = rng.uniform(0.2, 0.8) * size
    start, heading = [
        (np.array([t, -5.0]), np.pi / 2),  # from the north edge going south (y grows south)
        (np.array([size + 5.0, t]), np.pi),
        (np.array([t, size + 5.0]), -np.pi / 2),
        (np.array([-5.0, t]), 0.0),
    ][side]
    heading += rng.uniform(-0.5, 0.5)
    xy = smooth_walk(rng, start, heading, 3.0 * size, 2.0, 0.035)
    inside = _inside_box(xy, size, 6.0)
    out = np.flatnonzero(~inside[1:])  # first exit after the start
    return xy[: out[0] + 2] if out.size else xy


def carve_stream(height: np.ndarray, res: float, dist: np.ndarray, width: float, depth: float) -> np.ndarray:
    """Lower the ground into a valley + channel around a centreline; returns the carved depth."""
    valley = 0.9 * depth * np.exp(-((dist / (6.0 * width)) ** 2))
    half = width / 2.0
    x = np.clip(dist / half, 0.0, 1.0)
    channel = depth * (1.0 - x**2) ** 0.5 * (dist < half)
    carved = valley + channel
    height -= carved
    return carved


def lake_ring(rng: np.random.Generator, centre: np.ndarray, radius: float) -> np.ndarray:
    """Closed irregular ring around ``centre`` (local metres)."""
    th = np.linspace(0, 2 * np.pi, 120, endpoint=False)
    r = np.ones_like(th)
    for k in (2, 3, 5):
        r += rng.uniform(0.03, 0.12) * np.sin(k * th + rng.uniform(0, 2 * np.pi))
    ring = centre + radius * r[:, None] * np.stack([np.cos(th), np.sin(th)], axis=1)
    return np.vstack([ring, ring[:1]])


def ring_mask(ring: np.ndarray, shape: tuple[int, int], res: float) -> np.ndarray:
    """Pixels whose centres lie inside the polygon ``ring`` (even-odd rule, vectorised)."""
    from matplotlib.path import Path as MPath  # matplotlib's point-in-polygon is exact and fast

    lo = np.floor(ring.min(axis=0) / res).astype(int)
    hi = np.ceil(ring.max(axis=0) / res).astype(int)
    c0, r0 = max(lo[0], 0), max(lo[1], 0)
    c1, r1 = min(hi[0] + 1, shape[1]), min(hi[1] + 1, shape[0])
    mask = np.zeros(shape, dtype=bool)
    if c1 <= c0 or r1 <= r0:
        return mask
    yy, xx = (np.mgrid[r0:r1, c0:c1] + 0.5) * res
    inside = MPath(ring).contains_points(np.stack([xx.ravel(), yy.ravel()], axis=1))
    mask[r0:r1, c0:c1] = inside.reshape(yy.shape)
    return mask


def make_water(rng: np.random.Generator, height: np.ndarray, res: float, size: float) -> Hydro:
    """Add 0-1 stream and 0-2 lakes to ``height`` (in place); ditches come later, beside ways."""
    hyd = Hydro()
    shape = height.shape
    carved = np.zeros(shape)
    water = np.zeros(shape, dtype=bool)
    if rng.random() < 0.75:
        xy = stream_line(rng, size)
        s = Waterway("stream", xy, float(rng.uniform(3.0, 5.5)), float(rng.uniform(0.9, 1.6)), True,
                     mapped=bool(rng.random() < 0.9))
        dist, _ = nearest_line([xy], shape, res)
        carved += carve_stream(height, res, dist, s.width, s.depth)
        water |= dist < 0.35 * s.width
        hyd.streams.append(s)
    r_max = min(30.0, size / 2.0 - 16.0)  # lakes keep 15 m off the scene edges
    for _ in range(int(rng.choice([0, 1, 1, 2])) if r_max >= 8.0 else 0):
        radius = float(rng.uniform(min(12.0, 0.6 * r_max), r_max))
        for _try in range(20):
            c = rng.uniform(radius + 15, size - radius - 15, size=2)
            m = ring_mask(lake_ring(np.random.default_rng(0), c, radius * 1.3), shape, res)
            if not (water & m).any():
                break
        ring = lake_ring(rng, c, radius)
        m = ring_mask(ring, shape, res)
        if not m.any():
            continue
        shore = ring_mask(lake_ring(np.random.default_rng(1), c, radius * 1.15), shape, res) & ~m
        level = float(np.percentile(height[shore], 15)) if shore.any() else float(height[m].mean())
        # Basin: ground inside at or below the level so the surface is flat and held by the banks.
        dist_in = nearest_line([ring], shape, res)[0]
        height[m] = level - np.minimum(dist_in[m] * 0.15, 2.0)
        hyd.lakes.append(Lake(ring, level, mapped=bool(rng.random() < 0.85)))
        water |= m
    hyd.water = water
    hyd.channel_depth = carved
    hyd.ditch_depth = np.zeros(shape)
    return hyd


def carve_ditches(
    rng: np.random.Generator, height: np.ndarray, res: float, hyd: Hydro, lines: list[np.ndarray],
    edges: list[float],
) -> None:
    """Dig dry roadside ditches beside ``lines``, with crossing gaps (culverts, field entrances).

    Each ditch lies outside a way edge at signed ``edges`` (half widths, sign = side).
    """
    for xy, edge in zip(lines, edges):
        width, depth = float(rng.uniform(1.4, 2.2)), float(rng.uniform(0.6, 1.1))
        off = np.sign(edge) * (abs(edge) + 0.5 + width / 2.0)
        side = offset_polyline(resample_by_arclength(xy, 1.0), off)
        # Crossings every 30-90 m: the ditch is split into runs with 5-9 m gaps.
        s, n = int(rng.integers(0, 10)), len(side)
        while s < n:
            run = int(rng.uniform(30, 90))
            if len(side[s : s + run]) >= 8:
                hyd.ditches.append(Waterway("ditch", side[s : s + run], width, depth, False,
                                            mapped=bool(rng.random() < 0.5)))
            s += run + int(rng.uniform(5, 9))
    shape = height.shape
    if not hyd.ditches:
        return
    dist, idx = nearest_line([d.xy for d in hyd.ditches], shape, res)
    widths = np.array([d.width for d in hyd.ditches])[np.maximum(idx, 0)]
    depths = np.array([d.depth for d in hyd.ditches])[np.maximum(idx, 0)]
    x = np.clip(dist / (widths / 2.0), 0.0, 1.0)
    d = depths * (1.0 - x) * (idx >= 0)  # V-shaped: steep sides (depth over ~0.8 m)
    height -= d
    hyd.ditch_depth = np.maximum(hyd.ditch_depth, d)
