"""Costmaps on disk: float32 cost in [0, 1] and the nav2 uint8 coding, as GeoTIFFs (no torch).

nav2 coding (``nav2_costmap_2d/cost_values.hpp``): 0 free, 1-252 traversable (cost scaled),
253 inscribed (within the robot's inscribed radius of a lethal cell), 254 lethal, 255 unknown.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import rasterio
from scipy.ndimage import distance_transform_edt

from lightning_trav import InputError
from lightning_trav.geo.grid import SceneGrid
from lightning_trav.geo.raster_io import read_geotiff, write_geotiff
from lightning_trav.planning.costs import LETHAL
from lightning_trav.runtime.calibration import IDENTITY, Calibration

NAV2_FREE, NAV2_INSCRIBED, NAV2_LETHAL, NAV2_UNKNOWN = 0, 253, 254, 255
NAV2_MAX_TRAVERSABLE = 252


def cost_to_nav2(
    cost: np.ndarray, *, lethal: float = LETHAL, unknown: np.ndarray | None = None, inscribed_cells: float = 0.0
) -> np.ndarray:
    """uint8 nav2 coding of a float cost grid: (0, lethal) -> 1..252, NaN / ``unknown`` -> 255."""
    c = np.asarray(cost, dtype=np.float64)  # lethal exactly as the planner sees it
    out = np.empty(c.shape, np.uint8)
    finite = np.isfinite(c)
    frac = np.clip(np.where(finite, c, 0.0) / lethal, 0.0, 1.0)
    scaled = np.clip(np.ceil(frac * NAV2_MAX_TRAVERSABLE), 1, NAV2_MAX_TRAVERSABLE).astype(np.uint8)
    out[:] = np.where(frac <= 0.0, NAV2_FREE, scaled)
    is_lethal = finite & (c >= lethal)
    if inscribed_cells > 0 and is_lethal.any():
        near = distance_transform_edt(~is_lethal) <= inscribed_cells
        out[near] = NAV2_INSCRIBED
    out[is_lethal] = NAV2_LETHAL
    unk = ~finite if unknown is None else (~finite | np.asarray(unknown, bool))
    out[unk] = NAV2_UNKNOWN
    return out


def nav2_to_cost(codes: np.ndarray) -> np.ndarray:
    """Approximate inverse of :func:`cost_to_nav2`: float32 cost, lethal/inscribed 1.0, unknown NaN."""
    codes = np.asarray(codes, np.uint8)
    c = codes.astype(np.float32) / NAV2_MAX_TRAVERSABLE
    c[codes >= NAV2_INSCRIBED] = 1.0
    c[codes == NAV2_UNKNOWN] = np.nan
    return c


def write_costmaps(
    out_dir: str | Path, cost: np.ndarray, grid: SceneGrid, *, lethal: float = LETHAL,
    unknown: np.ndarray | None = None, inscribed_cells: float = 0.0, stem: str = "costmap",
    tags: dict | None = None,
) -> tuple[Path, Path]:
    """Write ``<stem>.tif`` (float32, NaN nodata) and ``<stem>_nav2.tif`` (uint8) atomically.

    Both are Cloud-Optimised GeoTIFFs (tiled, overviews).

    ``unknown`` (e.g. cells without LiDAR) is coded 255 in the nav2 map only: the float map keeps
    the model's cost there, which is what the planner uses.
    """
    out_dir = Path(out_dir)
    c = np.asarray(cost, np.float32)
    t = {"encoding": "cost in [0,1], C = 1 - traversability; NaN unknown", "lethal": lethal, **(tags or {})}
    f = write_geotiff(out_dir / f"{stem}.tif", c, grid, nodata=np.nan, band_names=["cost"], tags=t, cog=True)
    codes = cost_to_nav2(c, lethal=lethal, unknown=unknown, inscribed_cells=inscribed_cells)
    t8 = {"encoding": "nav2: 0 free, 1-252 scaled cost, 253 inscribed, 254 lethal, 255 unknown", **(tags or {})}
    u = write_geotiff(out_dir / f"{stem}_nav2.tif", codes, grid, nodata=NAV2_UNKNOWN, band_names=["nav2_cost"], tags=t8,
                      cog=True)
    return f, u


def read_costmap(path: str | Path) -> tuple[np.ndarray, SceneGrid]:
    """A float32 costmap GeoTIFF (or a nav2 uint8 one, decoded) with its grid."""
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: costmap not found")
    try:
        arr, grid = read_geotiff(path)
    except Exception as exc:  # noqa: BLE001 - rasterio raises several types for unreadable files
        raise InputError(f"{path}: not a readable GeoTIFF costmap ({type(exc).__name__})") from None
    if arr.ndim != 2:
        raise InputError(f"{path}: costmap must have one band, found {arr.shape[0]}")
    if arr.dtype == np.uint8:
        return nav2_to_cost(arr), grid
    return arr.astype(np.float32), grid


CALIBRATION_TAG = "calibration"  # JSON of the T-to-cost calibration the cost was built with (onboard writes it)


def costmap_calibration(path: str | Path) -> Calibration:
    """The calibration a costmap GeoTIFF records (``onboard`` tags it), the identity when it records none.

    The cost in the file is already calibrated; what replan and the ROS node take from it is the
    length weight to plan at (``Calibration.length_weight``).
    """
    with rasterio.open(path) as src:
        raw = src.tags().get(CALIBRATION_TAG)
    if not raw:
        return IDENTITY
    try:
        d = json.loads(raw)
    except json.JSONDecodeError:
        raise InputError(f"{path}: tag '{CALIBRATION_TAG}' is not valid JSON: {raw[:60]!r}") from None
    return Calibration.from_dict(d, f"{path}: tag '{CALIBRATION_TAG}'")
