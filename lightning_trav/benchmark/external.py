"""External costmaps (``--costmap NAME=PATTERN``): other tools' GeoTIFFs on the scene grid.

One GeoTIFF per scene (``{scene}`` in the pattern is replaced by the scene id; a pattern without
it names one file covering every scene). Values are costs: float in [0, 1] (>= 1 lethal, NaN or
the nodata value impassable), or uint8 in the nav2 coding (0 free .. 252 traversable, 253
inscribed and 254 lethal -> lethal, 255 unknown -> impassable; decoded by
lightning_trav.runtime.costmap_io). A file on another CRS, resolution or extent is
reprojected onto the scene grid with rasterio.warp: averaged when it is finer than the scene
(cost of the whole cell), bilinear when coarser. Scene cells it does not cover are impassable.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rasterio
from rasterio.errors import NotGeoreferencedWarning, RasterioError
from rasterio.warp import Resampling, reproject, transform_bounds

from lightning_trav import InputError
from lightning_trav.geo.grid import SceneGrid
from lightning_trav.output_dirs import safe_component
from lightning_trav.runtime.costmap_io import NAV2_UNKNOWN, nav2_to_cost


@dataclass(frozen=True)
class ExternalSpec:
    """A named external costmap source: NAME=PATTERN."""

    name: str
    pattern: str

    def path_for(self, scene_id: str) -> Path:
        """The file holding this costmap for one scene."""
        # a scene id read from a downloaded meta.json must not point the pattern elsewhere
        return Path(self.pattern.replace("{scene}", safe_component(scene_id)))


def parse_costmap_spec(spec: str) -> ExternalSpec:
    """Parse ``NAME=PATTERN``; NAME is a column label, PATTERN a path with optional ``{scene}``."""
    name, sep, pattern = spec.partition("=")
    name = name.strip()
    if not sep or not name or not pattern:
        raise InputError(f"--costmap {spec}: expected NAME=PATTERN, e.g. oversee=maps/{{scene}}_cost.tif")
    if not all(ch.isalnum() or ch in "-_." for ch in name):
        raise InputError(f"--costmap {spec}: NAME may hold letters, digits, '-', '_' and '.' only")
    return ExternalSpec(name, pattern)


def _same_grid(src: rasterio.DatasetReader, grid: SceneGrid) -> bool:
    if src.crs is None or src.crs != grid.crs or (src.height, src.width) != grid.shape:
        return False
    return all(
        abs(a - b) <= 1e-6 * max(1.0, abs(b)) for a, b in zip(tuple(src.transform)[:6], tuple(grid.transform)[:6])
    )


def _to_cost(arr: np.ndarray, nodata, path: Path) -> np.ndarray:
    """Raw band values -> float32 cost in [0, 1] (NaN impassable), by dtype."""
    if arr.dtype == np.uint8:
        out = nav2_to_cost(arr)
        if nodata is not None and nodata != NAV2_UNKNOWN:
            out[arr == nodata] = np.nan
        return out
    out = arr.astype(np.float32)
    if nodata is not None and not np.isnan(nodata):
        out[arr == nodata] = np.nan
    finite = out[np.isfinite(out)]
    if finite.size and finite.min() < 0:
        raise InputError(f"{path}: negative cost {float(finite.min()):.4g}; expected costs in [0, 1] (C = 1 - T)")
    if finite.size and finite.max() > 1.0 + 1e-6 and arr.dtype.kind in "iu":
        raise InputError(
            f"{path}: integer costs up to {int(finite.max())}; expected uint8 nav2 coding or float costs in [0, 1]"
        )
    return np.minimum(out, np.float32(1.0))  # above 1 is lethal, the same as 1


def load_external_costmap(path: str | Path, grid: SceneGrid) -> np.ndarray:
    """The costmap in ``path`` on ``grid`` as float32 (H, W), reprojected when the grids differ."""
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: external costmap not found")
    try:
        with warnings.catch_warnings():
            # An ungeoreferenced file gets its own one-line error below, not a GDAL warning.
            warnings.simplefilter("ignore", NotGeoreferencedWarning)
            src = rasterio.open(path)
        with src:
            if src.count < 1:
                raise InputError(f"{path}: no raster band")
            if _same_grid(src, grid):
                return _to_cost(src.read(1), src.nodata, path)
            if src.crs is None:
                raise InputError(
                    f"{path}: grid {src.height}x{src.width} differs from the scene's "
                    f"{grid.height}x{grid.width} and the file has no CRS to reproject from"
                )
            if src.transform.is_identity:
                raise InputError(f"{path}: no georeferencing (identity transform); cannot place it on the scene grid")
            try:
                left, bottom, right, top = transform_bounds(src.crs, grid.crs, *src.bounds, densify_pts=21)
            except (RasterioError, ValueError, RuntimeError) as exc:
                raise InputError(f"{path}: cannot transform its bounds to the scene CRS ({exc})") from None
            gl, gb, gr, gt = grid.bounds
            if not (left < gr and gl < right and bottom < gt and gb < top):
                raise InputError(
                    f"{path}: does not overlap the scene (its bounds in the scene CRS "
                    f"{left:.1f}, {bottom:.1f}, {right:.1f}, {top:.1f}; scene {gl:.1f}, {gb:.1f}, {gr:.1f}, {gt:.1f})"
                )
            cost = _to_cost(src.read(1), src.nodata, path)
            src_crs, src_transform = src.crs, src.transform
    except RasterioError as exc:
        raise InputError(f"{path}: not a readable GeoTIFF ({exc})") from None
    # Pixel size of the source in scene units, to choose between averaging and interpolation.
    src_res = min((right - left) / cost.shape[1], (top - bottom) / cost.shape[0])
    method = Resampling.average if src_res < grid.res * 0.75 else Resampling.bilinear
    out = np.full(grid.shape, np.nan, np.float32)
    try:
        reproject(
            cost, out, src_transform=src_transform, src_crs=src_crs, src_nodata=np.nan,
            dst_transform=grid.transform, dst_crs=grid.crs, dst_nodata=np.nan, resampling=method,
        )
    except (RasterioError, ValueError, RuntimeError) as exc:
        raise InputError(f"{path}: cannot reproject onto the scene grid ({exc})") from None
    if not np.isfinite(out).any():
        raise InputError(f"{path}: no valid cost falls on the scene grid after reprojection")
    return out


def external_costmap(spec: ExternalSpec, scene_id: str, grid: SceneGrid) -> np.ndarray:
    """The costmap of ``spec`` for one scene."""
    return load_external_costmap(spec.path_for(scene_id), grid)
