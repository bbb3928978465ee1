"""LAS/LAZ reading (chunked, laspy + lazrs), CRS resolution, reprojection to NAD83 UTM metres, G_res choice.

Points come out in metres in the UTM zone of the data's centre (NAD83 in North America), with
heights converted by the CRS's vertical unit (the horizontal unit when the CRS has no vertical
part: a State Plane file in US feet stores z in feet too). Noise (classes 7 and 18) and
withheld points are dropped because 3DEP tiles carry them and they would spike cell heights.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import laspy
import numba
import numpy as np
from pyproj import CRS as PCRS
from pyproj.exceptions import CRSError, ProjError
from rasterio.crs import CRS
from rasterio.errors import CRSError as RioCRSError

from lightning_trav import InputError
from lightning_trav.geo.crs import to_wgs84, transformer, utm_crs_for

NOISE_CLASSES = (7, 18)  # ASPRS low / high noise
MIN_POINTS_PER_CELL = 15  # the method's rule for choosing G_res
CHUNK_POINTS = 2_000_000
DENSITY_TILE_M = 10.0  # tile edge for the density estimate
_LATTICE_TOL_M = 1e-3  # max error of the interpolated reprojection
LIDAR_SUFFIXES = (".laz", ".las")


@dataclass
class LidarPoints:
    """A point cloud in a metric projected CRS."""

    x: np.ndarray  # float64 (N,)
    y: np.ndarray
    z: np.ndarray  # metres
    intensity: np.ndarray  # uint16 (N,)
    crs: CRS
    source: Path
    source_crs: str  # WKT of the file's (or overridden) CRS
    n_read: int  # points in the file before dropping noise / withheld
    extra: dict = field(default_factory=dict)
    classification: np.ndarray | None = None  # uint8 ASPRS class (N,); None: not read
    first_return: np.ndarray | None = None  # bool (N,): return number 1 (the pulse's first echo)

    @property
    def n_points(self) -> int:
        """Points kept."""
        return int(self.x.shape[0])

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(left, bottom, right, top) of the points."""
        return (float(self.x.min()), float(self.y.min()), float(self.x.max()), float(self.y.max()))


def _why(exc: BaseException) -> str:
    """First line of an exception's message (or its type), for one-line errors."""
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def parse_crs(text: str, what: str) -> PCRS:
    """A pyproj CRS from user text (EPSG code, WKT, PROJ string), or a one-line InputError."""
    try:
        return PCRS.from_user_input(text)
    except (CRSError, TypeError, ValueError) as exc:
        raise InputError(f"{what}: cannot parse CRS {text!r} ({_why(exc)})") from None


def header_crs(header: laspy.LasHeader, path: Path) -> PCRS | None:
    """CRS stored in a LAS header (OGC WKT VLR, or GeoTIFF keys), None when absent."""
    try:
        crs = header.parse_crs()
    except Exception as exc:  # noqa: BLE001 - laspy raises many types for malformed VLRs
        raise InputError(f"{path}: unreadable CRS in the LAS header ({_why(exc)})") from None
    return crs


def vertical_to_metres(crs: PCRS) -> float:
    """Metres per z unit: the vertical axis' unit, else the horizontal one for projected CRSs."""
    for sub in crs.sub_crs_list or []:
        if sub.is_vertical:
            return float(sub.axis_info[0].unit_conversion_factor)
    if crs.is_projected:
        return float(crs.axis_info[0].unit_conversion_factor)
    return 1.0


def _horizontal(crs: PCRS) -> PCRS:
    """The horizontal part of a (possibly compound) CRS."""
    for sub in crs.sub_crs_list or []:
        if not sub.is_vertical:
            return sub
    return crs


@numba.njit(cache=True)  # O(N) arithmetic; serial keeps the compile short
def _bilinear_lattice(x, y, gx, gy, lx0, ly0, step, nx, ny):  # pragma: no cover - numba
    n = x.shape[0]
    ox = np.empty(n, np.float64)
    oy = np.empty(n, np.float64)
    for i in range(n):
        fx = (x[i] - lx0) / step
        fy = (y[i] - ly0) / step
        ix = min(max(math.floor(fx), 0), nx - 2)
        iy = min(max(math.floor(fy), 0), ny - 2)
        tx = fx - ix
        ty = fy - iy
        w00 = (1 - tx) * (1 - ty)
        w10 = tx * (1 - ty)
        w01 = (1 - tx) * ty
        w11 = tx * ty
        ox[i] = w00 * gx[iy, ix] + w10 * gx[iy, ix + 1] + w01 * gx[iy + 1, ix] + w11 * gx[iy + 1, ix + 1]
        oy[i] = w00 * gy[iy, ix] + w10 * gy[iy, ix + 1] + w01 * gy[iy + 1, ix] + w11 * gy[iy + 1, ix + 1]
    return ox, oy


class PointReprojector:
    """Exact pyproj transform on a lattice over the cloud's bounds, bilinear in between.

    Map projections are smooth at the scale of a LiDAR tile, so a lattice whose spacing is
    halved until the mid-cell error is below 1 mm reprojects tens of millions of points at
    memory speed instead of pyproj's ~1.5 M points/s.
    """

    def __init__(self, src: PCRS, dst: CRS, bounds: tuple[float, float, float, float], unit_m: float, path: Path):
        self.path = path
        try:
            self.tr = transformer(src.to_wkt(), dst)
        except (ProjError, CRSError, RioCRSError) as exc:
            raise InputError(f"{path}: cannot transform the point CRS to {dst} ({_why(exc)})") from None
        left, bottom, right, top = bounds
        step = 200.0 / unit_m
        span = max(right - left, top - bottom, 1e-6)
        while True:
            lat = self._build(left, bottom, right, top, step)
            if lat is None:
                break
            err = self._mid_error(*lat)
            if err <= _LATTICE_TOL_M or step * unit_m < 1.0 or span / step > 4000:
                break
            step /= 2.0
        self.lattice = lat

    def _exact(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        try:
            ox, oy = self.tr.transform(x, y, errcheck=True)
        except ProjError as exc:
            raise InputError(f"{self.path}: cannot transform the point CRS to UTM ({_why(exc)})") from None
        ox, oy = np.asarray(ox, np.float64), np.asarray(oy, np.float64)
        if not (np.all(np.isfinite(ox)) and np.all(np.isfinite(oy))):
            raise InputError(f"{self.path}: the point CRS cannot be transformed to UTM (non-finite coordinates)")
        return ox, oy

    def _build(self, left, bottom, right, top, step):
        nx = max(2, math.ceil((right - left) / step) + 2)
        ny = max(2, math.ceil((top - bottom) / step) + 2)
        lx0, ly0 = left - 0.5 * step, bottom - 0.5 * step
        xs = lx0 + step * np.arange(nx)
        ys = ly0 + step * np.arange(ny)
        X, Y = np.meshgrid(xs, ys)
        gx, gy = self._exact(X.ravel(), Y.ravel())
        return gx.reshape(ny, nx), gy.reshape(ny, nx), lx0, ly0, step, nx, ny

    def _mid_error(self, gx, gy, lx0, ly0, step, nx, ny) -> float:
        mx = lx0 + step * (np.arange(nx - 1) + 0.5)
        my = ly0 + step * (np.arange(ny - 1) + 0.5)
        X, Y = np.meshgrid(mx, my)
        ex, ey = self._exact(X.ravel(), Y.ravel())
        ix, iy = _bilinear_lattice(X.ravel(), Y.ravel(), gx, gy, lx0, ly0, step, nx, ny)
        return float(np.max(np.hypot(ex - ix, ey - iy)))

    def __call__(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Reprojected (x, y) in the destination CRS (metres)."""
        x = np.ascontiguousarray(x, np.float64)
        y = np.ascontiguousarray(y, np.float64)
        ox, oy = _bilinear_lattice(x, y, *self.lattice)
        # points beyond the lattice (a header whose bounds are stale) get the exact transform
        _, _, lx0, ly0, step, nx, ny = self.lattice
        out = (x < lx0) | (x > lx0 + step * (nx - 1)) | (y < ly0) | (y > ly0 + step * (ny - 1))
        if out.any():
            ox[out], oy[out] = self._exact(x[out], y[out])
        return ox, oy


def _open(path: Path, lidar_crs: str | None) -> tuple[laspy.LasReader, PCRS]:
    if not path.exists():
        raise InputError(f"{path}: file not found")
    if path.stat().st_size == 0:
        raise InputError(f"{path}: empty file")
    try:
        # decode only what the rasters use: LAS 1.4 layered LAZ then skips GPS time, RGB, ...
        selection = (laspy.DecompressionSelection.XY_RETURNS_CHANNEL | laspy.DecompressionSelection.Z
                     | laspy.DecompressionSelection.CLASSIFICATION | laspy.DecompressionSelection.FLAGS
                     | laspy.DecompressionSelection.INTENSITY)
        reader = laspy.open(path, laz_backend=laspy.LazBackend.LazrsParallel, decompression_selection=selection)
    except Exception as exc:  # noqa: BLE001 - laspy/lazrs raise many types on damaged headers
        raise InputError(f"{path}: not a readable LAS/LAZ file ({_why(exc)})") from None
    if lidar_crs:
        crs = parse_crs(lidar_crs, f"{path} (--lidar-crs)")
    else:
        crs = header_crs(reader.header, path)
        if crs is None:
            reader.close()
            raise InputError(f"{path}: no CRS in the LAS header (no WKT or GeoTIFF keys); pass --lidar-crs")
    return reader, crs


def read_lidar(path: str | Path, lidar_crs: str | None = None, chunk_points: int = CHUNK_POINTS) -> LidarPoints:
    """Read a LAS/LAZ file in chunks into metres in the NAD83/WGS84 UTM zone of its centre."""
    path = Path(path)
    reader, src = _open(path, lidar_crs)
    with reader:
        h = reader.header
        n_total = int(h.point_count)
        if n_total == 0:
            raise InputError(f"{path}: the file holds no points")
        hsrc = _horizontal(src)
        if not (hsrc.is_projected or hsrc.is_geographic):
            raise InputError(f"{path}: CRS {hsrc.name!r} is neither projected nor geographic; cannot place it on Earth")
        unit_h = float(hsrc.axis_info[0].unit_conversion_factor) if hsrc.is_projected else 111_000.0
        unit_z = vertical_to_metres(src)
        mins, maxs = np.asarray(h.mins, np.float64), np.asarray(h.maxs, np.float64)
        if not (np.all(np.isfinite(mins)) and np.all(np.isfinite(maxs)) and np.all(maxs >= mins)):
            raise InputError(f"{path}: header bounds are invalid ({mins} .. {maxs})")
        bounds = (mins[0], mins[1], maxs[0], maxs[1])
        try:
            lon, lat = to_wgs84(hsrc.to_wkt(), np.array([(mins[0] + maxs[0]) / 2]), np.array([(mins[1] + maxs[1]) / 2]))
        except (ProjError, CRSError, RioCRSError) as exc:
            raise InputError(f"{path}: CRS cannot be transformed to WGS84 ({_why(exc)})") from None
        if not (np.isfinite(lon[0]) and np.isfinite(lat[0]) and abs(lat[0]) <= 90):
            raise InputError(f"{path}: CRS cannot be transformed to WGS84 (centre maps to {lon[0]}, {lat[0]})")
        aou = hsrc.area_of_use
        near = aou is None or (aou.west - 5 <= lon[0] <= aou.east + 5 and aou.south - 5 <= lat[0] <= aou.north + 5)
        if not near:
            raise InputError(f"{path}: points centre on lon {lon[0]:.2f}, lat {lat[0]:.2f}, far outside the area of "
                             f"{hsrc.name!r} (wrong CRS? pass --lidar-crs)")
        dst = utm_crs_for(float(lon[0]), float(lat[0]))
        same = PCRS.from_user_input(dst.to_wkt()).equals(hsrc, ignore_axis_order=True)
        reproject = None if same else PointReprojector(hsrc, dst, bounds, unit_h, path)

        x = np.empty(n_total, np.float64)
        y = np.empty(n_total, np.float64)
        z = np.empty(n_total, np.float64)
        inten = np.empty(n_total, np.uint16)
        cls = np.empty(n_total, np.uint8)  # the ground model reads the classes and first returns
        first = np.empty(n_total, bool)
        kept = 0
        read = 0
        try:
            for pts in reader.chunk_iterator(chunk_points):
                m = len(pts)
                read += m
                pc = np.asarray(pts.classification)
                keep = ~np.isin(pc, NOISE_CLASSES)
                try:
                    keep &= ~np.asarray(pts.withheld, dtype=bool)
                except (AttributeError, ValueError, KeyError):
                    pass
                k = int(keep.sum())
                px = np.asarray(pts.x, np.float64)[keep]
                py = np.asarray(pts.y, np.float64)[keep]
                if reproject is not None:
                    px, py = reproject(px, py)
                x[kept:kept + k] = px
                y[kept:kept + k] = py
                z[kept:kept + k] = np.asarray(pts.z, np.float64)[keep] * unit_z
                inten[kept:kept + k] = np.asarray(pts.intensity)[keep]
                cls[kept:kept + k] = pc[keep]
                # return number 0 (a legacy writer's "unset") counts as a first return
                first[kept:kept + k] = np.asarray(pts.return_number)[keep] <= 1
                kept += k
        except InputError:
            raise
        except Exception as exc:  # noqa: BLE001 - lazrs/laspy raise many types on damaged data
            raise InputError(f"{path}: truncated or corrupt point data after {read} of {n_total} points "
                             f"({_why(exc)})") from None
        if read < n_total:
            raise InputError(f"{path}: truncated: {read} of {n_total} points in the header could be read")
    if kept == 0:
        raise InputError(f"{path}: no points left after dropping noise and withheld points")
    if kept < n_total:
        x, y, z, inten = x[:kept].copy(), y[:kept].copy(), z[:kept].copy(), inten[:kept].copy()
        cls, first = cls[:kept].copy(), first[:kept].copy()
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y)) and np.all(np.isfinite(z))):
        raise InputError(f"{path}: non-finite coordinates after reprojection")
    extra = {"source_crs_name": src.name, "source_unit_m": unit_h if hsrc.is_projected else None, "z_unit_m": unit_z,
             "las_version": str(h.version), "point_format": int(h.point_format.id)}
    return LidarPoints(x, y, z, inten, dst, path, src.to_wkt(), n_total, extra, cls, first)


def point_density(x: np.ndarray, y: np.ndarray, tile: float = DENSITY_TILE_M, chunk: int = CHUNK_POINTS) -> float:
    """Points per m^2: median over occupied ``tile`` x ``tile`` m squares (robust to holes and strip overlap)."""
    if x.size == 0:
        return 0.0
    x_min, y_min = float(x.min()), float(y.min())
    nx = math.floor((float(x.max()) - x_min) / tile) + 1
    ny = math.floor((float(y.max()) - y_min) / tile) + 1
    counts = np.zeros(nx * ny, np.int64)
    for a in range(0, x.size, chunk):  # chunked: O(chunk) temporaries for tens of millions of points
        ix = ((x[a:a + chunk] - x_min) / tile).astype(np.int64)
        iy = ((y[a:a + chunk] - y_min) / tile).astype(np.int64)
        counts += np.bincount(iy * nx + ix, minlength=nx * ny)
    counts = counts[counts > 0]
    # drop sparsely hit squares at the footprint's edge: below a quarter of the median
    med = np.median(counts)
    full = counts[counts >= 0.25 * med]
    return float(np.median(full) / (tile * tile))


def choose_g_res(density: float, min_points: int = MIN_POINTS_PER_CELL, img_res: float | None = None) -> float:
    """Smallest cell edge whose expected count is >= ``min_points``, rounded up to a multiple of ``img_res``."""
    if density <= 0:
        raise ValueError("point density must be positive")
    g = math.sqrt(min_points / density)
    quantum = img_res if img_res else 0.05
    k = max(1, math.ceil(g / quantum - 1e-9))
    return float(k * quantum)
