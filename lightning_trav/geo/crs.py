"""CRS choice (NAD83 / WGS84 UTM zone from the data) and coordinate transforms (always_xy)."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from pyproj import CRS as PCRS
from pyproj import Transformer
from rasterio.crs import CRS


def utm_zone_for(lon: float, lat: float) -> tuple[int, bool]:
    """UTM zone number and north flag for a WGS84 position."""
    zone = int(np.floor((lon + 180.0) / 6.0)) % 60 + 1
    return zone, lat >= 0


@lru_cache(maxsize=32)
def _area_of_use(epsg: int) -> tuple[float, float, float, float] | None:
    aou = PCRS.from_epsg(epsg).area_of_use
    return None if aou is None else (aou.west, aou.south, aou.east, aou.north)


def utm_crs_for(lon: float, lat: float, datum: str = "NAD83") -> CRS:
    """The UTM CRS holding (lon, lat), NAD83 where that datum's zone applies, else WGS84.

    NAD83 (EPSG:269xx) inside that zone's EPSG area of use (Canada, USA, Puerto Rico), else WGS84
    (EPSG:326xx north / 327xx south of the equator).
    """
    zone, north = utm_zone_for(lon, lat)
    if datum == "NAD83" and north and 1 <= zone <= 23:
        # By longitude alone, Mexico, Central America, Colombia and Venezuela got NAD83 zones
        # whose area of use excludes them; their national datums follow ITRF / WGS84.
        box = _area_of_use(26900 + zone)
        if box is not None and box[0] <= lon <= box[2] and box[1] <= lat <= box[3]:
            return CRS.from_epsg(26900 + zone)
    return CRS.from_epsg((32600 if north else 32700) + zone)


@lru_cache(maxsize=64)
def _transformer(src_wkt: str, dst_wkt: str) -> Transformer:
    return Transformer.from_crs(PCRS.from_wkt(src_wkt), PCRS.from_wkt(dst_wkt), always_xy=True)


def transformer(src: CRS | str | int, dst: CRS | str | int) -> Transformer:
    """Cached pyproj transformer with x/lon first (always_xy=True)."""
    return _transformer(CRS.from_user_input(src).to_wkt(), CRS.from_user_input(dst).to_wkt())


def to_wgs84(crs: CRS | str | int, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(lon, lat) of projected points."""
    return transformer(crs, 4326).transform(x, y)


def from_wgs84(crs: CRS | str | int, lon: np.ndarray, lat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Projected (x, y) of (lon, lat) points."""
    return transformer(4326, crs).transform(lon, lat)


def linear_unit_to_metres(crs: CRS | str | int) -> float:
    """Metres per horizontal unit of a projected CRS (0.3048006 for US survey feet)."""
    pc = PCRS.from_user_input(CRS.from_user_input(crs).to_wkt())
    axis = pc.axis_info[0]
    return float(axis.unit_conversion_factor)
