"""Routes as waypoints and their GeoJSON / GPX / CSV writers (no torch).

Grid cells -> scene CRS -> UTM -> WGS84, resampled at a fixed spacing.
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from xml.sax.saxutils import escape

import numpy as np
from pyproj import CRS as PCRS
from rasterio.crs import CRS

import lightning_trav
from lightning_trav.geo.crs import to_wgs84, transformer, utm_crs_for
from lightning_trav.geo.geojson import line_geometry
from lightning_trav.geo.grid import SceneGrid
from lightning_trav.geo.polyline import chord_stations, drop_repeated_points, point_at
from lightning_trav.geo.raster_io import atomic_path
from lightning_trav.planning.costs import LETHAL
from lightning_trav.planning.line_of_sight import clear_stations


@dataclass
class Waypoints:
    """A route as waypoints: UTM (easting, northing) in ``utm_crs`` and WGS84 (lon, lat)."""

    easting: np.ndarray
    northing: np.ndarray
    lon: np.ndarray
    lat: np.ndarray
    utm_crs: CRS

    def __len__(self) -> int:
        return int(self.easting.size)

    @property
    def epsg(self) -> int | None:
        """EPSG code of the UTM CRS."""
        return self.utm_crs.to_epsg()

    @property
    def zone(self) -> str:
        """UTM zone such as '10N'."""
        return PCRS.from_user_input(self.utm_crs.to_wkt()).utm_zone or "?"


def utm_crs_of(grid: SceneGrid) -> CRS:
    """The grid's own CRS when it is UTM, else the UTM zone holding the grid centre."""
    pc = PCRS.from_user_input(grid.crs.to_wkt())
    if pc.utm_zone:
        return grid.crs
    left, bottom, right, top = grid.bounds
    lon, lat = to_wgs84(grid.crs, np.array([(left + right) / 2]), np.array([(bottom + top) / 2]))
    return utm_crs_for(float(lon[0]), float(lat[0]))


def route_waypoints(cells: np.ndarray, grid: SceneGrid, spacing_m: float, utm_crs: CRS | None = None, *,
                    cost: np.ndarray | None, lethal: float = LETHAL) -> Waypoints:
    """Waypoints every ``spacing_m`` metres (measured in UTM) along a route of grid cells, never across a blocked cell.

    Every route writer (GeoJSON, GPX, CSV, the replan replies, the ROS 2 path) takes its
    waypoints from here. Resampled at ``spacing_m``, the straight segment between two waypoints
    can cut the corner of a lethal or unknown block the grid path goes around; with ``cost``
    (the planner's costmap, obstacles included), grid-path vertices are added wherever a segment
    would touch a cell the planner may not enter (``planning.line_of_sight``), so those gaps are
    shorter than ``spacing_m``. ``cost=None`` (no costmap at hand) gives the plain resampling.
    """
    utm = utm_crs or utm_crs_of(grid)
    cells = drop_repeated_points(np.asarray(cells))
    x, y = grid.cell_to_world(cells[:, 0], cells[:, 1])
    e, n = transformer(grid.crs, utm).transform(x, y)
    en = np.stack([np.asarray(e, np.float64), np.asarray(n, np.float64)], axis=1)
    if len(en) < 2:  # start == goal: one waypoint
        pts = en.copy()
    else:
        if spacing_m <= 0:
            raise ValueError(f"waypoint spacing must be positive, got {spacing_m}")
        seg, u = chord_stations(en, spacing_m)
        if cost is not None:
            seg, u = clear_stations(cells + 0.5, seg, u, cost, lethal)  # cell centres, in cell units
        pts = point_at(en, seg, u)
    lon, lat = transformer(utm, 4326).transform(pts[:, 0], pts[:, 1])
    return Waypoints(pts[:, 0], pts[:, 1], np.asarray(lon), np.asarray(lat), utm)


def write_waypoints_csv(path: str | Path, wp: Waypoints) -> Path:
    """CSV of waypoints: UTM easting/northing at full precision (repr), zone, EPSG, lon, lat."""
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["index", "easting", "northing", "utm_zone", "epsg", "lon", "lat"])
        for i in range(len(wp)):
            w.writerow([i, repr(float(wp.easting[i])), repr(float(wp.northing[i])), wp.zone, wp.epsg,
                        repr(float(wp.lon[i])), repr(float(wp.lat[i]))])
    return Path(path)


def write_routes_geojson(path: str | Path, routes: list[dict], chosen: Waypoints) -> Path:
    """GeoJSON (RFC 7946, lon/lat): every alternative as a LineString, the chosen one's waypoints as Points.

    ``routes``: dicts with ``lonlat`` (N, 2) and the route's properties. A route of one position
    (start and goal in one cell: nothing to drive) is a Point feature of kind ``route``, since
    RFC 7946 requires two or more positions in a LineString.
    """
    feats = []
    for r in routes:
        props = {k: v for k, v in r.items() if k != "lonlat"}
        feats.append({"type": "Feature", "properties": {"kind": "route", **props},
                      "geometry": line_geometry(r["lonlat"])})
    for i in range(len(chosen)):
        feats.append({"type": "Feature",
                      "properties": {"kind": "waypoint", "index": i, "easting": float(chosen.easting[i]),
                                     "northing": float(chosen.northing[i]), "utm_epsg": chosen.epsg},
                      "geometry": {"type": "Point", "coordinates": [float(chosen.lon[i]), float(chosen.lat[i])]}})
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps({"type": "FeatureCollection", "features": feats}))
    return Path(path)


def elevation_at(wp: Waypoints, grid: SceneGrid, height: np.ndarray) -> np.ndarray:
    """Height (m, the LiDAR's vertical datum) of the cell under each waypoint.

    NaN off the grid or where the scene has no LiDAR.
    """
    x, y = transformer(wp.utm_crs, grid.crs).transform(wp.easting, wp.northing)
    r, c = grid.world_to_cell(np.asarray(x), np.asarray(y))
    inside = grid.contains_cell(r, c)
    out = np.full(len(wp), np.nan)
    out[inside] = np.asarray(height, np.float64)[r[inside], c[inside]]
    return out


def write_gpx(path: str | Path, routes: list[Waypoints], names: list[str], *, descriptions: list[str] | None = None,
              elevations: list[np.ndarray | None] | None = None) -> Path:
    """GPX 1.1 with every route as its own <rte> of <rtept>, best first.

    Lat/lon with 9 decimals (~ 0.1 mm), each point with <ele> where its elevation is known.
    """
    now = datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        (f'<gpx version="1.1" creator="lightning_trav {lightning_trav.__version__}" '
         'xmlns="http://www.topografix.com/GPX/1/1">'),
        f"  <metadata><name>{escape(names[0] if names else 'route')}</name><time>{now}</time></metadata>",
    ]
    for k, wp in enumerate(routes):
        lines.append(f"  <rte><name>{escape(names[k])}</name>")
        if descriptions:
            lines.append(f"    <desc>{escape(descriptions[k])}</desc>")
        ele = None if elevations is None else elevations[k]
        for i in range(len(wp)):
            e = "" if ele is None or not np.isfinite(ele[i]) else f"<ele>{ele[i]:.3f}</ele>"
            lines.append(
                f'    <rtept lat="{wp.lat[i]:.9f}" lon="{wp.lon[i]:.9f}">{e}<name>R{k}WP{i:03d}</name></rtept>'
            )
        lines.append("  </rte>")
    lines += ["</gpx>", ""]
    with atomic_path(path) as tmp:
        tmp.write_text("\n".join(lines))
    return Path(path)
