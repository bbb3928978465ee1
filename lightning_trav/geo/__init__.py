"""Geometry without torch: scene grids, CRS choice and conversion, atomic GeoTIFF I/O."""

from lightning_trav.geo.crs import from_wgs84, to_wgs84, transformer, utm_crs_for
from lightning_trav.geo.grid import SceneGrid
from lightning_trav.geo.raster_io import atomic_path, read_geotiff, write_geotiff

__all__ = [
    "SceneGrid",
    "atomic_path",
    "from_wgs84",
    "read_geotiff",
    "to_wgs84",
    "transformer",
    "utm_crs_for",
    "write_geotiff",
]
