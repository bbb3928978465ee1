"""Polylines in local scene metres (east, south from the scene's top-left corner) and rasters of them."""

from __future__ import annotations

import numpy as np
from scipy.ndimage import distance_transform_edt
from shapely.geometry import LineString

from lightning_trav.geo.polyline import resample_by_arclength


def chaikin(xy: np.ndarray, iterations: int = 3) -> np.ndarray:
    """Corner-cutting smoothing that keeps both end points (curves like a driven line)."""
    for _ in range(iterations):
        if len(xy) < 3:
            return xy
        q = 0.75 * xy[:-1] + 0.25 * xy[1:]
        r = 0.25 * xy[:-1] + 0.75 * xy[1:]
        mid = np.empty((2 * len(q), 2))
        mid[0::2], mid[1::2] = q, r
        xy = np.vstack([xy[:1], mid[1:-1], xy[-1:]])
    return xy


def cells_to_polyline(cells: np.ndarray, res: float, simplify_m: float = 1.5, smooth: int = 3) -> np.ndarray:
    """A planner's (N, 2) row/col cells as a smooth polyline in local metres (cell centres)."""
    xy = np.stack([(cells[:, 1] + 0.5) * res, (cells[:, 0] + 0.5) * res], axis=1).astype(np.float64)
    if len(xy) > 2 and simplify_m > 0:
        xy = np.asarray(LineString(xy).simplify(simplify_m).coords)
    return chaikin(xy, smooth)


def smooth_walk(
    rng: np.random.Generator, start: np.ndarray, heading: float, length: float, step: float, wiggle: float
) -> np.ndarray:
    """A meandering line: heading performs a smoothed random walk (``wiggle`` rad per sqrt(m))."""
    n = max(int(length / step), 2)
    turn = rng.standard_normal(n) * wiggle * np.sqrt(step)
    kernel = np.hanning(max(int(25.0 / step), 3))
    turn = np.convolve(turn, kernel / kernel.sum() * 4.0, mode="same")
    h = heading + np.cumsum(turn)
    xy = np.cumsum(np.stack([np.cos(h), np.sin(h)], axis=1) * step, axis=0)
    return np.vstack([start, start + xy])


def offset_polyline(xy: np.ndarray, offset: float | np.ndarray) -> np.ndarray:
    """The polyline shifted sideways by ``offset`` metres (scalar or per point; sign = side)."""
    if len(xy) < 2:
        return xy.copy()
    t = np.gradient(xy, axis=0)
    t /= np.maximum(np.hypot(t[:, 0], t[:, 1]), 1e-9)[:, None]
    normal = np.stack([-t[:, 1], t[:, 0]], axis=1)
    return xy + np.reshape(offset, (-1, 1)) * normal


def rasterise_lines(lines: list[np.ndarray], shape: tuple[int, int], res: float) -> np.ndarray:
    """int32 label raster: 1 + index of the line through each pixel, 0 elsewhere (last wins)."""
    lab = np.zeros(shape, dtype=np.int32)
    for i, xy in enumerate(lines):
        if len(xy) < 1:
            continue
        p = resample_by_arclength(xy, res * 0.4) if len(xy) > 1 else xy
        r = np.floor(p[:, 1] / res).astype(np.int64)
        c = np.floor(p[:, 0] / res).astype(np.int64)
        ok = (r >= 0) & (r < shape[0]) & (c >= 0) & (c < shape[1])
        lab[r[ok], c[ok]] = i + 1
    return lab


def nearest_line(lines: list[np.ndarray], shape: tuple[int, int], res: float) -> tuple[np.ndarray, np.ndarray]:
    """Distance (m) from each pixel centre to the nearest line, and that line's index (-1: none)."""
    lab = rasterise_lines(lines, shape, res)
    if not lab.any():
        return np.full(shape, np.inf), np.full(shape, -1, dtype=np.int32)
    dist, (ri, ci) = distance_transform_edt(lab == 0, return_indices=True)
    return dist * res, lab[ri, ci] - 1


def distance_to(mask: np.ndarray, res: float) -> np.ndarray:
    """Distance (m) from each pixel to the nearest True pixel of ``mask`` (inf if none)."""
    if not mask.any():
        return np.full(mask.shape, np.inf)
    return distance_transform_edt(~mask) * res


def block_mean(a: np.ndarray, f: int) -> np.ndarray:
    """Mean over non-overlapping f x f blocks."""
    h, w = a.shape[0] // f, a.shape[1] // f
    return a[: h * f, : w * f].reshape(h, f, w, f).mean(axis=(1, 3))


def block_max(a: np.ndarray, f: int) -> np.ndarray:
    """Max over non-overlapping f x f blocks."""
    h, w = a.shape[0] // f, a.shape[1] // f
    return a[: h * f, : w * f].reshape(h, f, w, f).max(axis=(1, 3))


class BilinearSampler:
    """Bilinear sampling of pixel-centred rasters of one grid at fixed local points (x east, y south).

    The weights are computed once, so sampling many fields at the same points is cheap.
    """

    def __init__(self, shape: tuple[int, int], res: float, x: np.ndarray, y: np.ndarray):
        c = np.clip(np.asarray(x) / res - 0.5, 0, shape[1] - 1.000001)
        r = np.clip(np.asarray(y) / res - 0.5, 0, shape[0] - 1.000001)
        c0, r0 = np.floor(c).astype(np.int64), np.floor(r).astype(np.int64)
        fc, fr = c - c0, r - r0
        w = shape[1]
        self.idx = [r0 * w + c0, r0 * w + np.minimum(c0 + 1, w - 1),
                    np.minimum(r0 + 1, shape[0] - 1) * w + c0,
                    np.minimum(r0 + 1, shape[0] - 1) * w + np.minimum(c0 + 1, w - 1)]
        self.w = [(1 - fc) * (1 - fr), fc * (1 - fr), (1 - fc) * fr, fc * fr]

    def __call__(self, a: np.ndarray) -> np.ndarray:
        """Values of raster ``a`` at the points."""
        flat = a.ravel()
        return sum(flat[i] * w for i, w in zip(self.idx, self.w))


def sample_bilinear(a: np.ndarray, res: float, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear sample of a pixel-centred raster at local metres (x east, y south), edge-clamped."""
    return BilinearSampler(a.shape, res, x, y)(a)


def upsample_to(a: np.ndarray, res_src: float, shape: tuple[int, int], res_dst: float) -> np.ndarray:
    """Bilinear resample of a pixel-centred raster onto a finer grid over the same footprint."""
    y = (np.arange(shape[0]) + 0.5) * res_dst
    x = (np.arange(shape[1]) + 0.5) * res_dst
    # Separable: interpolate rows then columns (exact for bilinear).
    r = np.clip(y / res_src - 0.5, 0, a.shape[0] - 1.000001)
    r0 = np.floor(r).astype(np.int64)
    fr = (r - r0)[:, None]
    tmp = a[r0] * (1 - fr) + a[np.minimum(r0 + 1, a.shape[0] - 1)] * fr
    c = np.clip(x / res_src - 0.5, 0, a.shape[1] - 1.000001)
    c0 = np.floor(c).astype(np.int64)
    fc = c - c0
    return tmp[:, c0] * (1 - fc) + tmp[:, np.minimum(c0 + 1, a.shape[1] - 1)] * fc
