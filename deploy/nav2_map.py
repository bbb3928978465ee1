"""Nav2 static maps: ``map.yaml`` + ``map.pgm`` that map_server loads, and the local ``map`` frame (no torch).

map_server (``nav2_map_server/src/map_io.cpp``) turns an image + YAML into a
``nav_msgs/OccupancyGrid`` (0-100, -1 unknown). We write ``mode: raw``, where a pixel's grey value
IS the occupancy (0..100; anything above 100 loads as unknown), so the map loads exactly:

* cost 0 -> 0 (free); 0 < cost < lethal -> 1..99 (``ceil(99 cost / lethal)``); cost >= lethal -> 100
  (occupied); no LiDAR / NaN -> pixel 255 -> -1 (unknown).

The static costmap layer with ``trinary_costmap: false`` and ``track_unknown_space: true`` then
gives 0 free, ``int(254 v / 100)`` for 1..99, 254 lethal and 255 no-information: the planner's
classes. (``trinary``/``scale`` cannot hold this: trinary keeps three classes, and scale marks
unknown only through an alpha channel, which PGM lacks.)

The ``map`` frame is the scene's UTM zone shifted by a stated UTM point (default: the costmap's
lower-left corner), x east and y north in metres, so ``x = easting - E0``, ``y = northing - N0``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pyproj import CRS as PCRS
from rasterio.crs import CRS

from lightning_trav import InputError
from lightning_trav.geo.crs import linear_unit_to_metres
from lightning_trav.geo.grid import SceneGrid
from lightning_trav.geo.raster_io import atomic_path
from lightning_trav.planning.costs import LETHAL

OCC_FREE, OCC_OCCUPIED, OCC_UNKNOWN = 0, 100, -1
PGM_UNKNOWN = 255  # what map_saver writes for unknown in raw mode; > 100 loads as -1
# map_server needs both thresholds in the YAML even in raw mode (it ignores them there).
OCCUPIED_THRESH, FREE_THRESH = 0.65, 0.25


@dataclass(frozen=True)
class MapFrame:
    """The robot's local ``map`` frame: UTM (``utm_crs``) shifted so that (E0, N0) is (0, 0)."""

    utm_crs: CRS
    origin_e: float
    origin_n: float

    @property
    def epsg(self) -> int | None:
        """EPSG code of the UTM CRS."""
        return self.utm_crs.to_epsg()

    def to_map(self, easting: np.ndarray | float, northing: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """UTM -> map frame (metres)."""
        return np.asarray(easting, np.float64) - self.origin_e, np.asarray(northing, np.float64) - self.origin_n

    def to_utm(self, x: np.ndarray | float, y: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Map frame -> UTM easting/northing."""
        return np.asarray(x, np.float64) + self.origin_e, np.asarray(y, np.float64) + self.origin_n

    def to_dict(self) -> dict:
        """JSON form, as written to summary.json."""
        zone = PCRS.from_user_input(self.utm_crs.to_wkt()).utm_zone
        return {"frame": "map", "origin_utm": [self.origin_e, self.origin_n], "utm_epsg": self.epsg,
                "utm_zone": zone, "axes": "x = easting - origin_utm[0], y = northing - origin_utm[1] (metres)"}


def map_frame_for(grid: SceneGrid, origin_utm: tuple[float, float] | None = None) -> MapFrame:
    """The map frame of a UTM costmap grid; origin ``origin_utm`` or the grid's lower-left corner.

    InputError when the grid is not in a UTM CRS: a Nav2 map is axis-aligned metres, so another
    projection would have to be resampled first (``prepare`` always writes UTM scenes).
    """
    pc = PCRS.from_user_input(grid.crs.to_wkt())
    if not pc.utm_zone or abs(linear_unit_to_metres(grid.crs) - 1.0) > 1e-12:
        raise InputError(f"costmap: CRS {grid.crs.to_string()} is not UTM in metres; a Nav2 map frame needs one")
    if origin_utm is None:
        left, bottom, _, _ = grid.bounds
        origin_utm = (left, bottom)
    e0, n0 = (float(v) for v in origin_utm)
    if not (math.isfinite(e0) and math.isfinite(n0)):
        raise InputError(f"map origin: non-finite UTM point {origin_utm}")
    return MapFrame(grid.crs, e0, n0)


def cost_to_occupancy(cost: np.ndarray, *, lethal: float = LETHAL, unknown: np.ndarray | None = None) -> np.ndarray:
    """int8 occupancy (grid row order, north first): 0 free, 1..99 scaled, 100 lethal, -1 unknown."""
    c = np.asarray(cost, dtype=np.float64)
    finite = np.isfinite(c)
    frac = np.where(finite, c, 0.0) / lethal
    occ = np.clip(np.ceil(frac * 99.0), 1, 99).astype(np.int8)
    occ[finite & (c <= 0.0)] = OCC_FREE
    occ[finite & (c >= lethal)] = OCC_OCCUPIED  # exactly where the planner refuses to go
    unk = ~finite if unknown is None else (~finite | np.asarray(unknown, bool))
    occ[unk] = OCC_UNKNOWN
    return occ


def occupancy_to_pgm(occ: np.ndarray) -> np.ndarray:
    """uint8 raw-mode pixels: the occupancy itself, unknown -> 255."""
    return np.where(occ < 0, PGM_UNKNOWN, occ.astype(np.int16)).astype(np.uint8)


def write_pgm(path: str | Path, pixels: np.ndarray) -> Path:
    """Binary 8-bit PGM (P5), first row at the top, atomically."""
    h, w = pixels.shape
    with atomic_path(path) as tmp:
        tmp.write_bytes(f"P5\n{w} {h}\n255\n".encode("ascii") + np.ascontiguousarray(pixels, np.uint8).tobytes())
    return Path(path)


def nav2_origin(grid: SceneGrid, frame: MapFrame) -> tuple[float, float, float]:
    """map_server ``origin``: the lower-left corner of the lower-left cell in the map frame, yaw 0."""
    left, bottom, _, _ = grid.bounds
    x, y = frame.to_map(left, bottom)
    return float(x), float(y), 0.0


def map_yaml_text(grid: SceneGrid, frame: MapFrame, image: str, *, lethal: float) -> str:
    """The YAML map_server reads, with the frame's UTM origin stated in comments."""
    ox, oy, yaw = nav2_origin(grid, frame)
    zone = PCRS.from_user_input(frame.utm_crs.to_wkt()).utm_zone
    lines = [
        "# Nav2 static map written by lightning_trav deploy.onboard (load with nav2_map_server).",
        f"# map frame = UTM zone {zone} (EPSG:{frame.epsg}) shifted by the origin below; x east, y north, metres:",
        f"#   x = easting - {frame.origin_e!r}, y = northing - {frame.origin_n!r}",
        f"# map_frame_origin_utm: [{frame.origin_e!r}, {frame.origin_n!r}]",
        f"# pixels (mode raw): 0 free (cost 0), 1-99 = ceil(99 cost / {lethal!r}), 100 lethal (cost >= {lethal!r}),",
        "#   255 unknown (no LiDAR). Costmap: trinary_costmap false, track_unknown_space true.",
        f"image: {image}",
        "mode: raw",
        f"resolution: {grid.res!r}",
        f"origin: [{ox!r}, {oy!r}, {yaw!r}]",
        "negate: 0",
        f"occupied_thresh: {OCCUPIED_THRESH}",
        f"free_thresh: {FREE_THRESH}",
        "",
    ]
    return "\n".join(lines)


def write_nav2_map(out_dir: str | Path, cost: np.ndarray, grid: SceneGrid, frame: MapFrame, *, lethal: float = LETHAL,
                   unknown: np.ndarray | None = None, stem: str = "map") -> tuple[Path, Path]:
    """Write ``<stem>.yaml`` + ``<stem>.pgm`` for map_server (each atomically); their paths."""
    out_dir = Path(out_dir)
    occ = cost_to_occupancy(cost, lethal=lethal, unknown=unknown)
    pgm = write_pgm(out_dir / f"{stem}.pgm", occupancy_to_pgm(occ))
    yaml_path = out_dir / f"{stem}.yaml"
    with atomic_path(yaml_path) as tmp:
        tmp.write_text(map_yaml_text(grid, frame, pgm.name, lethal=lethal))
    return yaml_path, pgm

