"""LiDAR points -> per-cell rasters: mean height, slope from voxel plane fit, inverted intensity, valid.

The hot path is two numba kernels: a counting sort of the points by cell (O(N), no global
sort of voxel keys) and a per-cell pass (GIL-free, threads share out ranges of cells) that averages height
and intensity over the cell's points, de-duplicates its voxels (edge ``voxel`` = 0.25 x G_res
by default) and fits a plane to the voxel centroids: the normal is the smallest eigenvector of
their 3x3 covariance, found in closed form. Voxel centroids rather than raw points weight the
fit by surface area, not by scan density (overlapping strips would otherwise dominate).
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor

import numba
import numpy as np

from lightning_trav.geo.grid import SceneGrid

VOXEL_FRACTION = 0.25  # voxel edge as a fraction of G_res
MIN_CELL_POINTS = 5  # default points a cell needs to be valid
MIN_CELL_VOXELS = 3  # a plane needs three non-collinear voxel centroids
INTENSITY_PERCENTILES = (1.0, 99.0)  # robust range mapped to [0, 1]
_INTENSITY_SAMPLE = 1_000_000  # points sampled for the percentiles (exact enough, O(1) memory)


@numba.njit(cache=True)  # O(N) and memory-bound: threads would buy little and cost a parfor compile
def cell_ids(x, y, x0, y0, res, width, height):  # pragma: no cover - numba
    """Flat cell index (row * width + col) of each point on a north-up grid, -1 outside."""
    n = x.shape[0]
    out = np.empty(n, np.int32)
    inv = 1.0 / res
    for i in range(n):
        c = math.floor((x[i] - x0) * inv)
        r = math.floor((y0 - y[i]) * inv)
        if c < 0 or c >= width or r < 0 or r >= height:
            out[i] = -1
        else:
            out[i] = r * width + c
    return out


@numba.njit(cache=True)
def _counting_sort(cell, n_cells):  # pragma: no cover - numba
    """Start offsets (n_cells + 1) and a permutation grouping point indices by cell."""
    counts = np.zeros(n_cells + 1, np.int64)
    for i in range(cell.shape[0]):
        c = cell[i]
        if c >= 0:
            counts[c + 1] += 1
    for c in range(n_cells):
        counts[c + 1] += counts[c]
    start = counts.copy()
    perm = np.empty(counts[n_cells], np.int32)  # caller guarantees N < 2**31
    for i in range(cell.shape[0]):
        c = cell[i]
        if c >= 0:
            perm[start[c]] = i
            start[c] += 1
    return counts, perm


@numba.njit(cache=True)
def _smallest_eigvec(a00, a01, a02, a11, a12, a22):  # pragma: no cover - numba
    """Smallest eigenvalue pair (lambda_min, lambda_mid) and unit eigenvector of a symmetric 3x3."""
    p1 = a01 * a01 + a02 * a02 + a12 * a12
    q = (a00 + a11 + a22) / 3.0
    scale = abs(a00) + abs(a11) + abs(a22)
    if p1 <= 1e-30 * scale * scale:
        # diagonal: the axis of the smallest diagonal entry
        if a00 <= a11 and a00 <= a22:
            return a00, min(a11, a22), 1.0, 0.0, 0.0
        if a11 <= a22:
            return a11, min(a00, a22), 0.0, 1.0, 0.0
        return a22, min(a00, a11), 0.0, 0.0, 1.0
    b00 = a00 - q
    b11 = a11 - q
    b22 = a22 - q
    p2 = b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * p1
    p = math.sqrt(p2 / 6.0)
    det = b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02) + a02 * (a01 * a12 - b11 * a02)
    r = det / (2.0 * p * p * p)
    r = min(1.0, max(-1.0, r))
    phi = math.acos(r) / 3.0
    lam_max = q + 2.0 * p * math.cos(phi)
    lam_min = q + 2.0 * p * math.cos(phi + 2.0 * math.pi / 3.0)
    lam_mid = 3.0 * q - lam_max - lam_min
    # the eigenvector is orthogonal to the rows of A - lam_min I: the largest cross product
    m00 = a00 - lam_min
    m11 = a11 - lam_min
    m22 = a22 - lam_min
    c0x = a01 * a12 - a02 * m11
    c0y = a02 * a01 - m00 * a12
    c0z = m00 * m11 - a01 * a01
    c1x = a01 * m22 - a02 * a12
    c1y = a02 * a02 - m00 * m22
    c1z = m00 * a12 - a01 * a02
    c2x = m11 * m22 - a12 * a12
    c2y = a12 * a02 - a01 * m22
    c2z = a01 * a12 - m11 * a02
    n0 = c0x * c0x + c0y * c0y + c0z * c0z
    n1 = c1x * c1x + c1y * c1y + c1z * c1z
    n2 = c2x * c2x + c2y * c2y + c2z * c2z
    if n0 >= n1 and n0 >= n2:
        vx, vy, vz, nn = c0x, c0y, c0z, n0
    elif n1 >= n2:
        vx, vy, vz, nn = c1x, c1y, c1z, n1
    else:
        vx, vy, vz, nn = c2x, c2y, c2z, n2
    if nn <= 0.0:
        return lam_min, lam_mid, 0.0, 0.0, 1.0
    inv = 1.0 / math.sqrt(nn)
    return lam_min, lam_mid, vx * inv, vy * inv, vz * inv


@numba.njit(cache=True, nogil=True)
def _cell_pass(
    x, y, z, inten, offsets, perm, x0, y0, res, width, vres, zbase, min_points, min_voxels, c_lo, c_hi,
    height, slope, imean, count,
):  # pragma: no cover - numba
    """Fill the outputs for cells [c_lo, c_hi); releases the GIL so threads split the cells."""
    sub = round(res / vres)  # voxels per cell edge in x and y
    if c_hi > c_lo:
        biggest = 0
        for c in range(c_lo, c_hi):
            biggest = max(biggest, offsets[c + 1] - offsets[c])
        keys = np.empty(biggest, np.int64)
        lx = np.empty(biggest, np.float64)
        ly = np.empty(biggest, np.float64)
        lz = np.empty(biggest, np.float64)
        order = np.empty(biggest, np.int64)
        for c in range(c_lo, c_hi):
            lo = offsets[c]
            n = offsets[c + 1] - lo
            count[c] = n
            if n == 0:
                continue
            row = c // width
            col = c - row * width
            cx = x0 + (col + 0.5) * res
            cy = y0 - (row + 0.5) * res
            zsum = 0.0
            isum = 0.0
            for k in range(n):
                i = perm[lo + k]
                px = x[i] - cx
                py = cy - y[i]
                pz = z[i] - zbase
                lx[k] = px
                ly[k] = py
                lz[k] = pz
                zsum += pz
                isum += inten[i]
                # local voxel key: sub-cell column/row (0..sub-1) and global z layer
                sx = min(sub - 1, max(0, math.floor((px + 0.5 * res) / vres)))
                sy = min(sub - 1, max(0, math.floor((py + 0.5 * res) / vres)))
                sz = math.floor(pz / vres)
                keys[k] = (sz * sub + sy) * sub + sx
            zmean = zsum / n
            height[c] = zbase + zmean
            imean[c] = isum / n
            if n < min_points:
                continue
            # sort the cell's points by voxel key: insertion sort beats a general sort at these sizes
            for k in range(n):
                order[k] = k
            if n <= 64:
                for a in range(1, n):
                    ka = keys[order[a]]
                    oa = order[a]
                    b = a - 1
                    while b >= 0 and keys[order[b]] > ka:
                        order[b + 1] = order[b]
                        b -= 1
                    order[b + 1] = oa
            else:
                order[:n] = np.argsort(keys[:n])
            # voxel centroids, accumulated into the covariance sums in one walk
            nv = 0
            sxv = 0.0
            syv = 0.0
            szv = 0.0
            sxx = 0.0
            sxy = 0.0
            sxz = 0.0
            syy = 0.0
            syz = 0.0
            szz = 0.0
            k = 0
            while k < n:
                key = keys[order[k]]
                ax = 0.0
                ay = 0.0
                az = 0.0
                m = 0
                while k < n and keys[order[k]] == key:
                    j = order[k]
                    ax += lx[j]
                    ay += ly[j]
                    az += lz[j] - zmean
                    m += 1
                    k += 1
                ax /= m
                ay /= m
                az /= m
                nv += 1
                sxv += ax
                syv += ay
                szv += az
                sxx += ax * ax
                sxy += ax * ay
                sxz += ax * az
                syy += ay * ay
                syz += ay * az
                szz += az * az
            if nv < min_voxels:
                continue
            mx = sxv / nv
            my = syv / nv
            mz = szv / nv
            a00 = sxx / nv - mx * mx
            a01 = sxy / nv - mx * my
            a02 = sxz / nv - mx * mz
            a11 = syy / nv - my * my
            a12 = syz / nv - my * mz
            a22 = szz / nv - mz * mz
            _lam_min, lam_mid, _vx, _vy, vz = _smallest_eigvec(a00, a01, a02, a11, a12, a22)
            # collinear centroids (a line of voxels) leave the plane undetermined
            if lam_mid <= 1e-6 * vres * vres:
                continue
            slope[c] = math.acos(min(1.0, abs(vz)))


def intensity_range(intensity: np.ndarray, percentiles: tuple[float, float] = INTENSITY_PERCENTILES,
                    seed: int = 0) -> tuple[float, float]:
    """Robust (low, high) intensity from percentiles of (a fixed sample of) the points."""
    if intensity.size > _INTENSITY_SAMPLE:
        idx = np.random.default_rng(seed).integers(0, intensity.size, _INTENSITY_SAMPLE)
        intensity = intensity[idx]
    lo, hi = np.percentile(intensity, percentiles)
    return float(lo), float(hi)


def rasterize_points(
    x: np.ndarray,
    y: np.ndarray,
    z: np.ndarray,
    intensity: np.ndarray,
    grid: SceneGrid,
    voxel: float | None = None,
    min_cell_points: int = MIN_CELL_POINTS,
    intensity_lohi: tuple[float, float] | None = None,
    threads: int | None = None,
) -> dict[str, np.ndarray]:
    """Per-cell rasters on ``grid`` from points in its CRS (metres).

    Returns float32 ``height`` (mean z), ``slope`` (arccos |n_z| in radians), ``inv_intensity``
    (1 - intensity normalised to [0, 1] by robust percentiles), uint8 ``valid`` and int32
    ``count``. Cells with fewer than ``min_cell_points`` points, fewer than three voxels or
    collinear voxels are invalid and NaN in every float raster; the mean height and intensity of
    such cells are not kept either, so no invalid cell carries a value. ``threads`` (default
    numba's thread count) split the per-cell pass.
    """
    n = int(np.asarray(x).shape[0])
    if not (np.asarray(y).shape[0] == n == np.asarray(z).shape[0] == np.asarray(intensity).shape[0]):
        raise ValueError("x, y, z and intensity must have the same length")
    voxel = float(grid.res * VOXEL_FRACTION if voxel is None else voxel)
    sub = grid.res / voxel
    if abs(sub - round(sub)) > 1e-6 or round(sub) < 1:
        raise ValueError(f"voxel {voxel} must divide the cell size {grid.res}")
    voxel = grid.res / round(sub)  # exact divisor despite float noise
    H, W = grid.shape
    if n == 0:
        nan = np.full((H, W), np.nan, np.float32)
        return {"height": nan, "slope": nan.copy(), "inv_intensity": nan.copy(),
                "valid": np.zeros((H, W), np.uint8), "count": np.zeros((H, W), np.int32)}
    x = np.ascontiguousarray(x, dtype=np.float64)
    y = np.ascontiguousarray(y, dtype=np.float64)
    z = np.ascontiguousarray(z, dtype=np.float64)
    if np.asarray(intensity).dtype.kind not in "fiu":
        raise ValueError("intensity must be numeric")
    # one dtype for every caller: each input signature is a separate (slow) numba compilation
    inten = np.ascontiguousarray(intensity, dtype=np.float32)
    if n >= 2**31:
        raise ValueError(f"{n} points exceed the int32 point index; rasterise in tiles")
    zbase = float(np.floor(np.min(z) / voxel) * voxel)
    cell = cell_ids(x, y, grid.x0, grid.y0, grid.res, W, H)
    offsets, perm = _counting_sort(cell, H * W)
    del cell
    n_cells = H * W
    height = np.full(n_cells, np.nan, np.float32)
    slope = np.full(n_cells, np.nan, np.float32)
    imean = np.full(n_cells, np.nan, np.float32)
    count = np.zeros(n_cells, np.int32)
    threads = max(1, int(threads or numba.get_num_threads()))
    # cell ranges holding equal numbers of points, several per thread to even out dense areas
    cuts = np.searchsorted(offsets, np.linspace(0, offsets[-1], 8 * threads + 1), side="left")
    cuts[0], cuts[-1] = 0, n_cells
    cuts = np.unique(np.minimum(cuts, n_cells))
    minp = max(int(min_cell_points), MIN_CELL_VOXELS)

    def run(k: int) -> None:
        _cell_pass(x, y, z, inten, offsets, perm, grid.x0, grid.y0, grid.res, W, voxel, zbase, minp,
                   MIN_CELL_VOXELS, int(cuts[k]), int(cuts[k + 1]), height, slope, imean, count)

    if threads == 1 or len(cuts) <= 2:
        for k in range(len(cuts) - 1):
            run(k)
    else:
        with ThreadPoolExecutor(max_workers=threads) as ex:
            list(ex.map(run, range(len(cuts) - 1)))
    lo, hi = intensity_range(inten) if intensity_lohi is None else intensity_lohi
    span = max(hi - lo, 1e-12)
    inv = (1.0 - np.clip((imean - np.float32(lo)) / np.float32(span), 0.0, 1.0)).astype(np.float32)
    valid = np.isfinite(slope)
    for a in (height, inv, slope):
        a[~valid] = np.nan
    return {
        "height": height.reshape(H, W),
        "slope": slope.reshape(H, W),
        "inv_intensity": inv.reshape(H, W),
        "valid": valid.reshape(H, W).astype(np.uint8),
        "count": count.reshape(H, W),
    }
