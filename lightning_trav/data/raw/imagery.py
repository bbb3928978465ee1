"""Orthophoto reading: any georeferenced raster GDAL opens, warped onto a scene's fine imagery grid.

GeoTIFF, or JPEG/PNG with a world file (.wld/.jgw, pixel-centre convention, GDAL converts it)
and a CRS in .aux.xml / .prj. The output grid is the LiDAR grid ``scaled(img_factor)``, so the
imagery pixels tile every LiDAR cell exactly.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rasterio
from rasterio.enums import ColorInterp, Resampling
from rasterio.errors import CRSError as RioCRSError
from rasterio.errors import RasterioIOError
from rasterio.warp import reproject, transform_bounds

from lightning_trav import InputError
from lightning_trav.geo.crs import transformer
from lightning_trav.geo.grid import SceneGrid

IMAGERY_SUFFIXES = (".tif", ".tiff", ".jpg", ".jpeg", ".png", ".jp2", ".vrt", ".img")


@dataclass(frozen=True)
class ImageryInfo:
    """What a source raster holds: CRS, ground resolution in metres, bounds in its CRS."""

    path: Path
    crs: rasterio.crs.CRS
    res_m: float
    bounds: tuple[float, float, float, float]
    width: int
    height: int
    count: int
    dtype: str


def _open(path: Path) -> rasterio.DatasetReader:
    if not path.exists():
        raise InputError(f"{path}: file not found")
    if path.stat().st_size == 0:
        raise InputError(f"{path}: empty file")
    try:
        return rasterio.open(path)
    except RasterioIOError as exc:
        raise InputError(f"{path}: not a raster GDAL can read ({str(exc).splitlines()[0]})") from None


def imagery_info(path: str | Path) -> ImageryInfo:
    """CRS, ground resolution (m) and bounds of an orthophoto, with one-line errors when unusable."""
    path = Path(path)
    with _open(path) as src:
        if src.crs is None:
            raise InputError(f"{path}: no CRS (add it to the GeoTIFF, or a .prj / .aux.xml beside the file)")
        if src.transform.is_identity or src.transform == rasterio.Affine.identity():
            raise InputError(f"{path}: not georeferenced (no geotransform, world file or GCPs)")
        t = src.transform
        px = float(np.hypot(t.a, t.d))
        py = float(np.hypot(t.b, t.e))
        try:
            if src.crs.is_projected:
                res_m = min(px, py) * float(src.crs.linear_units_factor[1])
            else:
                # geographic: measure one pixel on the ground in the local UTM zone
                cx = t.a * src.width / 2 + t.b * src.height / 2 + t.c
                cy = t.d * src.width / 2 + t.e * src.height / 2 + t.f
                from lightning_trav.geo.crs import to_wgs84, utm_crs_for

                lon, lat = to_wgs84(src.crs, np.array([cx]), np.array([cy]))
                utm = utm_crs_for(float(lon[0]), float(lat[0]))
                tr = transformer(src.crs, utm)
                xs, ys = tr.transform([cx, cx + t.a, cx + t.b], [cy, cy + t.d, cy + t.e])
                res_m = round(float(min(np.hypot(xs[1] - xs[0], ys[1] - ys[0]),
                                        np.hypot(xs[2] - xs[0], ys[2] - ys[0]))), 4)
        except (RioCRSError, ValueError) as exc:
            raise InputError(f"{path}: CRS unusable ({str(exc).splitlines()[0]})") from None
        if not np.isfinite(res_m) or res_m <= 0:
            raise InputError(f"{path}: invalid pixel size {px} x {py}")
        return ImageryInfo(path, src.crs, float(res_m), tuple(src.bounds), src.width, src.height, src.count,
                           src.dtypes[0])


def _rgb_bands(src: rasterio.DatasetReader) -> list[int]:
    """1-based band indexes of red, green, blue (grey replicated when there is one band)."""
    ci = list(src.colorinterp)
    if all(c in ci for c in (ColorInterp.red, ColorInterp.green, ColorInterp.blue)):
        return [ci.index(ColorInterp.red) + 1, ci.index(ColorInterp.green) + 1, ci.index(ColorInterp.blue) + 1]
    if src.count >= 3:
        return [1, 2, 3]
    return [1, 1, 1]


def check_covers(info: ImageryInfo, crs, extent: tuple[float, float, float, float], tol_px: float = 1.0) -> None:
    """Raise InputError unless the raster covers ``extent`` (left, bottom, right, top in ``crs``)."""
    try:
        x0, y0, x1, y1 = transform_bounds(crs, info.crs, *extent, densify_pts=21)
    except Exception as exc:  # noqa: BLE001 - GDAL/PROJ raise many types
        raise InputError(f"{info.path}: cannot transform the LiDAR extent into the imagery CRS ({exc})") from None
    L, B, R, T = info.bounds
    tol = tol_px * max(abs(R - L) / info.width, abs(T - B) / info.height)
    if x0 < L - tol or y0 < B - tol or x1 > R + tol or y1 > T + tol:
        raise InputError(
            f"{info.path}: imagery does not cover the LiDAR extent (imagery {L:.1f},{B:.1f},{R:.1f},{T:.1f} vs "
            f"LiDAR {x0:.1f},{y0:.1f},{x1:.1f},{y1:.1f} in the imagery CRS)"
        )


def coverage_mask(info: ImageryInfo, grid: SceneGrid, tol_px: float = 0.5) -> np.ndarray:
    """Bool (H, W): cells of ``grid`` whose four corners all fall on the raster's pixels."""
    rows = np.arange(grid.height + 1, dtype=np.float64)
    cols = np.arange(grid.width + 1, dtype=np.float64)
    C, R = np.meshgrid(cols, rows)
    x = grid.x0 + C.ravel() * grid.res
    y = grid.y0 - R.ravel() * grid.res
    try:
        sx, sy = transformer(grid.crs, info.crs).transform(x, y, errcheck=True)
    except Exception as exc:  # noqa: BLE001 - PROJ raises many types
        raise InputError(f"{info.path}: cannot transform the scene grid into the imagery CRS ({exc})") from None
    with rasterio.open(info.path) as src:
        inv = ~src.transform
    sx, sy = np.asarray(sx), np.asarray(sy)
    pc = inv.a * sx + inv.b * sy + inv.c
    pr = inv.d * sx + inv.e * sy + inv.f
    inside = (pc >= -tol_px) & (pc <= info.width + tol_px) & (pr >= -tol_px) & (pr <= info.height + tol_px)
    inside &= np.isfinite(pc) & np.isfinite(pr)
    ins = inside.reshape(grid.height + 1, grid.width + 1)
    return ins[:-1, :-1] & ins[1:, :-1] & ins[:-1, 1:] & ins[1:, 1:]


def _to_uint8(arr: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Stretch non-8-bit imagery (e.g. 16-bit) per band by its 0.5-99.5 percentiles."""
    out = np.zeros(arr.shape, np.uint8)
    for i in range(arr.shape[0]):
        v = arr[i][valid]
        if v.size == 0:
            continue
        lo, hi = np.percentile(v, [0.5, 99.5])
        out[i] = np.where(valid, np.clip((arr[i] - lo) / max(hi - lo, 1e-12) * 255.0 + 0.5, 0, 255), 0).astype(np.uint8)
    return out


def warp_imagery(path: str | Path, grid: SceneGrid, extent: tuple[float, float, float, float] | None = None,
                 check: bool = True) -> np.ndarray:
    """uint8 (3, H, W) RGB on ``grid`` (the fine imagery grid), bilinear, or averaged when coarsening.

    With ``check``, ``extent`` (default the grid's bounds) is the area the imagery must cover;
    pixels beyond the source are 0 (callers that crop themselves, like ``prepare``, pass
    ``check=False`` and mark those cells from :func:`coverage_mask` and :func:`warp_imagery_with_mask`).
    """
    return warp_imagery_with_mask(path, grid, extent, check)[0]


_U8_NODATA = 256  # uint8 imagery is warped into uint16 so that "no data" cannot be a colour


def warp_imagery_with_mask(path: str | Path, grid: SceneGrid, extent: tuple[float, float, float, float] | None = None,
                           check: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """:func:`warp_imagery`'s RGB and a bool (H, W) mask of the pixels that hold data in every band.

    No data: beyond the source, the file's nodata value, and NaN in float imagery (even when the
    file declares no nodata). Those pixels are 0 in the RGB; the mask tells them from black.
    """
    path = Path(path)
    info = imagery_info(path)
    if check:
        check_covers(info, grid.crs, extent or grid.bounds)
    resampling = Resampling.average if grid.res > 1.5 * info.res_m else Resampling.bilinear
    with _open(path) as src:
        bands = _rgb_bands(src)
        is_u8 = src.dtypes[0] == "uint8"
        dtype = np.uint16 if is_u8 else np.float32
        # float imagery: NaN pixels are nodata even when the file declares none (else one NaN
        # poisons the bilinear neighbours and the percentile stretch, and the RGB comes out 0)
        fill = _U8_NODATA if is_u8 else np.nan
        src_float = np.dtype(src.dtypes[0]).kind == "f"
        src_nodata = np.nan if src.nodata is None and src_float else src.nodata
        dst = np.full((3, grid.height, grid.width), fill, dtype)
        try:
            for k, b in enumerate(bands):
                reproject(rasterio.band(src, b), dst[k], dst_transform=grid.transform, dst_crs=grid.crs,
                          resampling=resampling, src_nodata=src_nodata, dst_nodata=fill)
        except Exception as exc:  # noqa: BLE001 - GDAL raises RasterioIOError or CPLE_* on damaged data
            raise InputError(f"{path}: truncated or corrupt raster data ({str(exc).splitlines()[0]})") from None
    if is_u8:
        has_data = (dst != _U8_NODATA).all(axis=0)
        return np.where(dst == _U8_NODATA, 0, dst).astype(np.uint8), has_data
    has_data = np.isfinite(dst).all(axis=0)
    valid = has_data & np.any(dst != 0, axis=0)
    return _to_uint8(np.nan_to_num(dst, nan=0.0, posinf=0.0, neginf=0.0), valid), has_data


def cells_with_data(has_data: np.ndarray, factor: int) -> np.ndarray:
    """Bool (H, W) of LiDAR cells whose ``factor`` x ``factor`` imagery pixels all hold data."""
    h, w = has_data.shape[0] // factor, has_data.shape[1] // factor
    return has_data[: h * factor, : w * factor].reshape(h, factor, w, factor).all(axis=(1, 3))
