"""Tiny raw datasets in the real formats `prepare` reads (LAZ, GeoTIFF, OSM GPKG, KML), seeded.

One generator for the data and reliability tests: a square scene of LiDAR points on a ramp,
imagery overhanging it by 10 m, an OSM track across its middle and a vehicle trace along it.
"""

from __future__ import annotations

from pathlib import Path

import laspy
import numpy as np
import rasterio
import shapely
from affine import Affine
from pyproj import CRS as PCRS
from pyproj import Transformer
from rasterio.crs import CRS

from lightning_trav.synth.writers import iso_times, write_gpkg, write_kml

UTM10 = CRS.from_epsg(26910)


def write_las(path: Path, x, y, z, intensity=None, crs=26910, classification=None, version="1.4",
              point_format=6) -> Path:
    """A real LAS/LAZ file (format by suffix) with a CRS in the header (WKT for 1.4, GeoTIFF keys before)."""
    n = len(x)
    header = laspy.LasHeader(version=version, point_format=point_format)
    header.scales = np.array([0.001, 0.001, 0.001])
    header.offsets = np.array([np.floor(np.min(x)), np.floor(np.min(y)), np.floor(np.min(z))])
    if crs is not None:
        header.add_crs(PCRS.from_user_input(crs))
    las = laspy.LasData(header)
    las.x, las.y, las.z = np.asarray(x), np.asarray(y), np.asarray(z)
    las.intensity = np.asarray(intensity if intensity is not None else np.full(n, 1000), np.uint16)
    las.classification = np.asarray(classification if classification is not None else np.full(n, 2), np.uint8)
    las.return_number = np.ones(n, np.uint8)
    las.number_of_returns = np.ones(n, np.uint8)
    las.write(path)
    return path


def write_tif(path: Path, arr: np.ndarray, crs, transform: Affine, **kw) -> Path:
    """A GeoTIFF of a (B, H, W) or (H, W) array."""
    arr = arr[None] if arr.ndim == 2 else arr
    with rasterio.open(path, "w", driver="GTiff", width=arr.shape[2], height=arr.shape[1], count=arr.shape[0],
                       dtype=arr.dtype.name, crs=crs, transform=transform, **kw) as dst:
        dst.write(arr)
    return path


def scene_origin(k: int, spacing_m: float = 1000.0) -> tuple[float, float]:
    """South-west corner (UTM 10N) of scene ``k``, scenes ``spacing_m`` apart on the 2 m grid."""
    return 494_100.0 + spacing_m * k, 4_877_100.0


def write_raw_scene(raw: Path, sid: str, k: int, size: float = 80.0, *, spacing_m: float = 1000.0,
                    slope: float = 0.1, osm: bool = True, traces: bool = True, speed: float = 8.0,
                    trace_m: float | None = None, wiggle_m: float = 0.0, stray: int = 0, seed: int = 0,
                    imagery: np.ndarray | None = None) -> None:
    """One ``size`` m square scene ``sid`` at ``scene_origin(k, spacing_m)``, written into ``raw``'s folders.

    LiDAR: 5 pts/m2 on a ramp rising ``slope`` m per m eastwards; ``stray`` of them 300 km
    north-east (a far-away blunder). Imagery: 0.5 m, random unless ``imagery`` is given. OSM: a
    track from 20 m west to 20 m east of the scene across its middle. Trace: one KML track at
    ``speed`` m/s over ``trace_m`` m (default ``3 * size``) from 20 m west of the scene along
    the track, ``wiggle_m`` sideways (a 25 m sine, partly off the mapped track) plus 0.5 m noise.
    """
    rng = np.random.default_rng(seed + k)
    x0, y0 = scene_origin(k, spacing_m)
    n = int(5 * size * size)
    x = x0 + rng.uniform(0, size, n)
    y = y0 + rng.uniform(0, size, n)
    if stray:
        x[:stray] += 300_000.0
        y[:stray] += 300_000.0
    z = 100.0 + slope * (x - x0)
    (raw / "pointcloud").mkdir(parents=True, exist_ok=True)
    write_las(raw / "pointcloud" / f"{sid}.laz", x, y, z, intensity=rng.integers(100, 4000, n))
    (raw / "geotiff").mkdir(parents=True, exist_ok=True)
    px = int(2 * (size + 20))
    img = rng.integers(0, 255, (3, px, px), dtype=np.uint8) if imagery is None else imagery
    write_tif(raw / "geotiff" / f"{sid}.tif", img, UTM10, Affine(0.5, 0, x0 - 10, 0, -0.5, y0 + size + 10))
    to_ll = Transformer.from_crs(UTM10, 4326, always_xy=True)
    yroad = y0 + size / 2
    if osm:
        (raw / "OSM").mkdir(parents=True, exist_ok=True)
        lo, la = to_ll.transform([x0 - 20, x0 + size + 20], [yroad, yroad])
        write_gpkg(raw / "OSM" / f"{sid}.gpkg", {"lines": {
            "geometry": [shapely.LineString(np.column_stack([lo, la]))],
            "fields": {"highway": ["track"], "tracktype": ["grade2"], "waterway": [None]},
            "crs": "EPSG:4326", "type": "LineString"}})
    if traces:
        (raw / "trajectories").mkdir(parents=True, exist_ok=True)
        t = np.arange(0, (3 * size if trace_m is None else trace_m) / speed, 1.0)
        tx = x0 - 20 + speed * t
        centre = yroad + wiggle_m * np.sin(tx / 25.0) if wiggle_m else yroad
        ty = centre + rng.normal(0, 0.5, t.size)
        lo, la = to_ll.transform(tx, ty)
        write_kml(raw / "trajectories" / f"{sid}.kml", sid, [
            {"id": f"{sid}-t0", "lon": lo, "lat": la, "ele": np.full(t.size, 100.0),
             "time": iso_times(np.datetime64("2023-05-01T10:00:00"), t)}])
