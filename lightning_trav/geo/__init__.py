"""Geometry without torch: scene grids, CRS choice and conversion, atomic GeoTIFF I/O."""

from lightning_trav.geo.grid import SceneGrid
from lightning_trav.geo.crs import utm_crs_for, transformer, to_wgs84, from_wgs84
from lightning_trav.geo.raster_io import write_geotiff, read_geotiff, atomic_path

__all__ = [
    "SceneGrid",
    "utm_crs_for",
    "transformer",
    "to_wgs84",
    "from_wgs84",
    "write_geotiff",
    "read_geotiff",
    "atomic_path",
]
