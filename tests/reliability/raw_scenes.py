"""Tiny raw scenes (LAZ + GeoTIFF + OSM GPKG + KML) for the reliability tests, seeded and small."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import shapely
from affine import Affine
from pyproj import Transformer
from rasterio.crs import CRS

from lightning_trav.synth.writers import iso_times, write_gpkg, write_kml
from tests.data.test_imagery import write_tif
from tests.data.test_lidar import write_las

UTM10 = CRS.from_epsg(26910)
ROOT = Path(__file__).resolve().parents[2]


def origin(k: int) -> tuple[float, float]:
    """South-west corner of scene ``k`` (scenes 1 km apart, on the 2 m grid)."""
    return 494_100.0 + 1000.0 * k, 4_877_100.0


def write_raw_scene(raw: Path, sid: str, k: int, size: float = 80.0, osm: bool = True, traces: bool = True,
                    stray: int = 0, seed: int = 0, imagery: np.ndarray | None = None) -> None:
    """One ``size`` m square scene, 5 pts/m2; ``stray`` points 300 km north-east (a far-away
    blunder; farther moves the header centre out of the UTM zone, a check of its own).
    """
    rng = np.random.default_rng(seed + k)
    x0, y0 = origin(k)
    n = int(5 * size * size)
    x = x0 + rng.uniform(0, size, n)
    y = y0 + rng.uniform(0, size, n)
    if stray:
        x[:stray] += 300_000.0
        y[:stray] += 300_000.0
    z = 100.0 + 0.1 * (x - x0)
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
        t = np.arange(0, 3 * size / 8.0, 1.0)
        tx = x0 - 20 + 8.0 * t
        ty = yroad + rng.normal(0, 0.5, t.size)
        lo, la = to_ll.transform(tx, ty)
        write_kml(raw / "trajectories" / f"{sid}.kml", sid, [
            {"id": f"{sid}-t0", "lon": lo, "lat": la, "ele": np.full(t.size, 100.0),
             "time": iso_times(np.datetime64("2023-05-01T10:00:00"), t)}])


def prepare_args(raw: Path, out: Path, *extra: str) -> list[str]:
    """`prepare` arguments that keep these tiny scenes (a 40 m trace is short) and no progress bar."""
    return ["--raw", str(raw), "--out", str(out), "--no-progress", "--trace-filter", "min_length_m=20", *extra]


def start_cli(args: list[str], **kw) -> subprocess.Popen:
    """``python -m lightning_trav ARGS`` as a real process, this worktree first on the path."""
    env = {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    return subprocess.Popen([sys.executable, "-m", "lightning_trav", *args], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)
