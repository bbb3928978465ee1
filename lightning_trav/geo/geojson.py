"""GeoJSON as GIS tools expect it (RFC 7946: WGS84 lon/lat), the projected original kept beside it.

The lon/lat file has no ``crs`` member; the scene-CRS original goes to a sibling
``<stem>_utm.geojson`` (no torch).

Writers build one FeatureCollection in the scene CRS (exact metres, what the project's readers use)
and call :func:`write_geojson_lonlat`, which writes both files atomically.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from rasterio.crs import CRS

from lightning_trav.geo.crs import transformer
from lightning_trav.geo.raster_io import atomic_path

LONLAT_DECIMALS = 9  # ~0.1 mm: below any cell size, and keeps the files small


def projected_sibling(path: str | Path) -> Path:
    """``routes/s.geojson`` -> ``routes/s_utm.geojson``: the same features in the scene CRS."""
    path = Path(path)
    return path.with_name(f"{path.stem}_utm{path.suffix}")


def line_geometry(coords: Any) -> dict:
    """A route's geometry: a LineString, or a Point for a one-position route (RFC 7946 LineStrings need two)."""
    pts = np.asarray(coords, dtype=np.float64).reshape(-1, 2).tolist()
    if not pts:
        raise ValueError("line_geometry: a route without positions")
    return {"type": "LineString", "coordinates": pts} if len(pts) >= 2 else {"type": "Point", "coordinates": pts[0]}


def crs_member(crs: CRS | str | int) -> dict:
    """The pre-RFC 7946 ``crs`` member (QGIS and GDAL place projected coordinates by it)."""
    crs = CRS.from_user_input(crs)
    epsg = crs.to_epsg()
    return {"type": "name", "properties": {"name": f"urn:ogc:def:crs:EPSG::{epsg}" if epsg else crs.to_wkt()}}


def _lonlat_coords(coords: Any, tr) -> Any:
    try:
        arr = np.asarray(coords, dtype=np.float64)
    except ValueError:  # ragged nesting: rings or parts of different lengths
        return [_lonlat_coords(c, tr) for c in coords]
    if arr.ndim == 1:  # one position (or an empty list)
        if arr.size == 0:
            return []
        lon, lat = tr.transform(arr[0], arr[1])
        return [round(float(lon), LONLAT_DECIMALS), round(float(lat), LONLAT_DECIMALS), *arr[2:].tolist()]
    if arr.ndim == 2:  # a list of positions: one transform call
        lon, lat = tr.transform(arr[:, 0], arr[:, 1])
        return np.column_stack([np.round(lon, LONLAT_DECIMALS), np.round(lat, LONLAT_DECIMALS), arr[:, 2:]]).tolist()
    return [_lonlat_coords(c, tr) for c in coords]  # polygons, multi-geometries


def to_lonlat(collection: dict, crs: CRS | str | int) -> dict:
    """An RFC 7946 copy of a FeatureCollection whose coordinates are in ``crs``."""
    tr = transformer(crs, 4326)
    feats = []
    for f in collection.get("features", []):
        g = f.get("geometry")
        if g is not None and g.get("type") != "GeometryCollection":
            g = {**g, "coordinates": _lonlat_coords(g["coordinates"], tr)}
        feats.append({**f, "geometry": g})
    out = {k: v for k, v in collection.items() if k not in ("crs", "features")}
    return {**out, "features": feats}


def write_geojson_lonlat(path: str | Path, collection: dict, crs: CRS | str | int) -> tuple[Path, Path]:
    """Write ``path`` in lon/lat (RFC 7946) and :func:`projected_sibling` in ``crs``; both paths."""
    path = Path(path)
    projected = {**collection, "crs": crs_member(crs)}
    sibling = projected_sibling(path)
    with atomic_path(sibling) as tmp:
        tmp.write_text(json.dumps(projected))
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(to_lonlat(collection, crs)))
    return path, sibling
