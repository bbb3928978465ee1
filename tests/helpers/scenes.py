"""Tiny prepared scenes in the real on-disk format, made by a seeded generator at test time.

The full pipeline (synth -> prepare) is exercised in its own tests; unit tests of training,
benchmark and deploy use these small scenes so they stay fast and independent of ingestion.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from rasterio.crs import CRS
from scipy.ndimage import gaussian_filter

from lightning_trav.data.scene import SceneMeta, write_index, write_meta
from lightning_trav.geo.grid import SceneGrid
from lightning_trav.geo.raster_io import write_geotiff

TEST_CRS = CRS.from_epsg(26910)  # NAD83 / UTM 10N
SCENE_SPACING_M = 10_000.0
CANOPY_M = 2.0  # canopy_cover counts first returns this far above the ground


def _smooth(rng: np.random.Generator, shape: tuple[int, int], sigma: float) -> np.ndarray:
    f = gaussian_filter(rng.standard_normal(shape), sigma)
    return (f - f.min()) / (np.ptp(f) + 1e-9)


def _polyline_through(rng: np.random.Generator, grid: SceneGrid, road_row: np.ndarray) -> np.ndarray:
    """A trajectory following the road with small lateral jitter, from near one edge to the other."""
    h, w = grid.shape
    c0, c1 = sorted(rng.integers(2, w - 2, size=2))
    if c1 - c0 < w // 2:
        c0, c1 = 2, w - 3
    cols = np.linspace(c0, c1, max(8, (c1 - c0) // 2)) + 0.5
    rows = np.interp(cols, np.arange(w) + 0.5, road_row + 0.5) + rng.normal(0, 0.3, cols.size)
    rows = np.clip(rows, 0.5, h - 0.5)
    x, y = grid.cell_to_world(rows - 0.5, cols - 0.5)
    return np.stack([x, y], axis=1)


def ground_model_rasters(
    dtm: np.ndarray, chm: np.ndarray, res: float, water: np.ndarray | None = None
) -> dict[str, np.ndarray]:
    """The ground model's rasters (``channels.GROUND_RASTERS`` + ``dtm_filled``) from a DTM and a CHM.

    What ``prepare`` writes from the DTM (``data/ground/surface.py``: Horn slope over 3x3 cells,
    step, plane roughness), the rest made here the simple way: canopy cover 1 where the vegetation
    is over CANOPY_M, ``water`` the water evidence (default none). NaN in ``dtm`` (no LiDAR)
    stays NaN in every float raster.
    """
    from lightning_trav.benchmark.baselines import fill_nearest
    from lightning_trav.data.ground.surface import horn_slope, max_step, plane_roughness

    dtm = np.asarray(dtm, np.float32)
    hole = ~np.isfinite(dtm)
    z = fill_nearest(dtm)
    out = {
        "dtm": dtm,
        "dtm_filled": np.zeros(dtm.shape, np.uint8),
        "chm": np.asarray(chm, np.float32),
        "canopy_cover": (np.asarray(chm) > CANOPY_M).astype(np.float32),
        "ground_slope": horn_slope(z, res).astype(np.float32),
        "ground_step": max_step(z).astype(np.float32),
        "ground_roughness": plane_roughness(z).astype(np.float32),
        "water_evidence": (np.zeros(dtm.shape) if water is None else np.asarray(water)).astype(np.float32),
    }
    for name, a in out.items():
        if a.dtype == np.float32:
            a[hole] = np.nan
    return out


def make_prepared_scene(
    root: Path, scene_id: str, index: int, size: int = 64, seed: int = 0, img_factor: int = 2,
    res: float = 1.0, n_traj: int = 3, ground: bool = False,
) -> Path:
    """Write one complete prepared scene (rasters, imagery, trajectories, meta.json).

    ``ground`` also writes the ground model (:func:`ground_model_rasters`): the DTM is ``height``
    less the vegetation (the mean of all returns sits above the ground where plants grow).
    """
    from lightning_trav.data.raw.rasterize import trajectory_count

    rng = np.random.default_rng(seed * 1000 + index)
    grid = SceneGrid(TEST_CRS, 500_000.0 + index * SCENE_SPACING_M, 4_900_000.0, res, size, size)
    h, w = grid.shape
    height = (100.0 + 8.0 * _smooth(rng, (h, w), 6)).astype(np.float32)
    gy, gx = np.gradient(height.astype(np.float64), res)
    slope = np.arctan(np.hypot(gx, gy)).astype(np.float32)
    road_row = np.clip(h / 2 + (h / 5) * np.sin(np.linspace(0, np.pi, w) + rng.uniform(0, 3)), 1, h - 2)
    road_row = np.round(road_row).astype(int)
    osm_track = np.zeros((h, w), np.uint8)
    osm_track[road_row, np.arange(w)] = 1
    osm_water = np.zeros((h, w), np.uint8)
    wr, wc = rng.integers(4, h // 4), rng.integers(4, w - 12)
    osm_water[wr : wr + 6, wc : wc + 8] = 1
    osm_road = np.zeros((h, w), np.uint8)
    osm_path = np.zeros((h, w), np.uint8)
    veg = _smooth(rng, (h, w), 3) > 0.6
    inv_int = np.clip(0.3 + 0.5 * veg + 0.1 * rng.standard_normal((h, w)), 0, 1).astype(np.float32)
    inv_int[osm_track == 1] = 0.1
    valid = np.ones((h, w), np.uint8)
    valid[-3:, :3] = 0
    for a in (height, slope, inv_int):
        a[valid == 0] = np.nan

    rgb = np.zeros((3, h, w), np.float32)
    rgb[0], rgb[1], rgb[2] = 90 + 40 * (1 - veg), 120 + 30 * (1 - veg), 60
    rgb[:, osm_track == 1] = np.array([170, 150, 120], np.float32)[:, None]
    rgb[:, osm_water == 1] = np.array([30, 50, 80], np.float32)[:, None]
    rgb = np.repeat(np.repeat(rgb, img_factor, axis=1), img_factor, axis=2)
    rgb = np.clip(rgb + rng.normal(0, 6, rgb.shape), 0, 255).astype(np.uint8)

    trajs = []
    for t in range(n_traj):
        xy = _polyline_through(rng, grid, road_row)
        length = float(np.hypot(*np.diff(xy, axis=0).T).sum())
        trajs.append({"id": f"{scene_id}_t{t}", "source": "tests.helpers", "xy": xy, "length_m": length})
    count = trajectory_count([t["xy"] for t in trajs], grid)

    d = Path(root) / scene_id
    d.mkdir(parents=True, exist_ok=True)
    for name, arr in {"height": height, "slope": slope, "inv_intensity": inv_int}.items():
        write_geotiff(d / f"{name}.tif", arr, grid, nodata=np.nan)
    for name, arr in {"valid": valid, "osm_road": osm_road, "osm_track": osm_track,
                      "osm_path": osm_path, "osm_water": osm_water}.items():
        write_geotiff(d / f"{name}.tif", arr, grid)
    write_geotiff(d / "traj_count.tif", count.astype(np.uint16), grid)
    if ground:
        chm = np.where(veg, 6.0, 0.0).astype(np.float32)
        chm[valid == 0] = np.nan
        for name, arr in ground_model_rasters(height - 0.3 * np.nan_to_num(chm), chm, res).items():
            write_geotiff(d / f"{name}.tif", arr, grid, nodata=None if arr.dtype == np.uint8 else np.nan)
    write_geotiff(d / "rgb.tif", rgb, grid.scaled(img_factor))
    feats = [
        {
            "type": "Feature",
            "geometry": {"type": "LineString", "coordinates": t["xy"].tolist()},
            "properties": {"id": t["id"], "source": t["source"], "length_m": t["length_m"],
                           "start": t["xy"][0].tolist(), "goal": t["xy"][-1].tolist(),
                           "n_points": len(t["xy"])},
        }
        for t in trajs
    ]
    (d / "trajectories.geojson").write_text(json.dumps({"type": "FeatureCollection", "features": feats}))
    meta = SceneMeta(
        scene_id=scene_id, grid=grid.to_dict(), img_res=res / img_factor, img_factor=img_factor,
        g_res=res, point_density=15.0 / res**2, n_points=int(15 * h * w),
        height_offset=float(np.nanmedian(height)), labeled=n_traj > 0, n_trajectories=n_traj,
        km_driven=sum(t["length_m"] for t in trajs) / 1000.0, share_outside_osm=0.0,
    )
    write_meta(d, meta)
    return d


def make_prepared_scenes(
    root: Path, n_scenes: int = 3, size: int = 64, seed: int = 0, img_factor: int = 2, ground: bool = False
) -> list[Path]:
    """Write ``n_scenes`` disjoint prepared scenes and the index under ``root`` (``ground``: with the ground model)."""
    root = Path(root)
    dirs = [make_prepared_scene(root, f"s{i:02d}", i, size, seed, img_factor, ground=ground)
            for i in range(n_scenes)]
    entries = []
    for d in dirs:
        meta = json.loads((d / "meta.json").read_text())
        g = SceneGrid.from_dict(meta["grid"])
        entries.append({"id": meta["scene_id"], "path": d.name, "bounds": list(g.bounds),
                        "crs": g.crs.to_string(), "labeled": meta["labeled"]})
    write_index(root, entries)
    return dirs


def autzen_raw_layout(real_data: Path, raw: Path) -> Path:
    """A raw dataset layout of symlinks to the real Autzen sample (LiDAR + JPEG orthophoto)."""
    import os

    src = Path(real_data) / "autzen"
    (raw / "pointcloud").mkdir(parents=True)
    (raw / "geotiff").mkdir()
    os.symlink(src / "autzen_trim.laz", raw / "pointcloud" / "autzen.laz")
    for name in ("autzen.jpg", "autzen.wld", "autzen.jpg.aux.xml"):
        os.symlink(src / name, raw / "geotiff" / name)
    return raw
