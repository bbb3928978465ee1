"""The steps of building one scene: LiDAR grid, imagery crop and warp, OSM masks, trajectory labels, files.

``prepare_scene.build_scene`` runs them in this order. Each step that finds something worth
telling the user (a crop, an empty OSM file, every trace filtered out) appends a line to the
scene's ``warn`` list, which ends up in ``meta.extra["warnings"]``.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from lightning_trav import InputError
from lightning_trav.data.channels import GROUND_MASK, GROUND_RASTERS, LIDAR_RASTERS, OSM_MASKS, RGB_FILE, VALID_FILE
from lightning_trav.data.ground.model import ground_model
from lightning_trav.data.prepare.config import PrepareConfig
from lightning_trav.data.raw.imagery import ImageryInfo, cells_with_data, coverage_mask, warp_imagery_with_mask
from lightning_trav.data.raw.lidar import DENSITY_TILE_M, LidarPoints, choose_g_res, point_density
from lightning_trav.data.raw.lidar_raster import rasterize_points
from lightning_trav.data.scene import TRAJ_COUNT_FILE, TRAJ_FILE
from lightning_trav.geo.grid import SceneGrid
from lightning_trav.geo.raster_io import write_geotiff


def check_size(path: Path, width: float, height: float, limit: int, what: str) -> None:
    """InputError when a raster of ``width`` x ``height`` would exceed ``limit`` cells."""
    if width * height > limit:
        raise InputError(f"{path}: the scene needs {what} of {width:.0f} x {height:.0f} = {width * height:.3g} cells "
                         f"(limit {limit:.3g}): stray far-away points or a too small --g-res? Crop the point "
                         f"cloud, or raise --g-res or --max-cells")


@dataclass
class LidarGrid:
    """The scene grid, its LiDAR rasters (``rasterize_points``' dict) and how the cell size was chosen."""

    grid: SceneGrid
    rasters: dict[str, np.ndarray]
    crs: Any  # the point cloud's (target) CRS, which the grid is in
    g_res: float
    factor: int  # imagery pixels per cell side
    density: float  # points per m^2
    source_crs_name: str | None
    ground: dict = field(default_factory=dict)  # meta.json's "ground" record (data/ground/model.py)


def lidar_grid(pts: LidarPoints, lidar_path: Path, img_res: float | None, cfg: PrepareConfig) -> LidarGrid:
    """Cell size (``--g-res`` or from the point density and the imagery's resolution), grid and LiDAR rasters."""
    # fewer points than one cell of the G_res rule needs: no grid (nor imagery cover) can mean anything
    need = max(cfg.min_points, cfg.min_cell_points)
    if pts.x.size < need:
        raise InputError(f"{lidar_path}: the point cloud has too few points ({pts.x.size} after dropping noise; "
                         f"a scene needs at least {need}, the points of one cell: --min-points)")
    ext = pts.bounds
    # before any grid-sized allocation (the density tiles are the first)
    check_size(lidar_path, (ext[2] - ext[0]) / DENSITY_TILE_M + 1, (ext[3] - ext[1]) / DENSITY_TILE_M + 1,
               cfg.max_cells, f"{DENSITY_TILE_M:g} m density tiles")
    density = point_density(pts.x, pts.y)
    if density <= 0:
        raise InputError(f"{lidar_path}: no points inside the scene footprint")
    if cfg.g_res:
        g_res = float(cfg.g_res)
    else:
        g_res = choose_g_res(density, cfg.min_points, img_res)
    factor = max(1, round(g_res / img_res)) if img_res else 1
    grid = SceneGrid.from_bounds(pts.crs, *ext, g_res)
    check_size(lidar_path, grid.width, grid.height, cfg.max_cells, f"LiDAR cells at G_res {g_res:.3g}")
    check_size(lidar_path, grid.width * factor, grid.height * factor, cfg.max_cells,
               f"imagery pixels at x{factor} per cell")
    r = rasterize_points(pts.x, pts.y, pts.z, pts.intensity, grid, min_cell_points=cfg.min_cell_points)
    ground = ground_model(pts, grid, cfg.ground_footprint_m)
    r.update(ground.rasters)
    return LidarGrid(grid, r, pts.crs, g_res, factor, density, pts.extra.get("source_crs_name"), ground.info)


def crop_to_imagery(scene_id: str, lidar: LidarGrid, info: ImageryInfo, img_path: Path, lidar_path: Path,
                    cfg: PrepareConfig, warn: list[str], rgb: np.ndarray,
                    has_data: np.ndarray) -> tuple[LidarGrid, float, np.ndarray]:
    """The LiDAR grid and ``rgb`` cropped to the cells the imagery covers, and the covered share of occupied cells.

    A cell is covered when the raster's footprint holds it and every imagery pixel of it holds
    data (``has_data``: not NaN, not nodata). InputError when the imagery covers less than
    ``--min-imagery-cover`` of the occupied cells; cells of the crop without imagery are marked invalid.
    """
    r, f = lidar.rasters, lidar.factor
    inside = coverage_mask(info, lidar.grid)
    covered = inside & cells_with_data(has_data, f)
    occupied = r["count"] > 0
    share = float((covered & occupied).sum() / max(occupied.sum(), 1))
    if share < cfg.min_imagery_cover:
        nodata = " with data (NaN and nodata pixels count as uncovered)" if (inside & ~covered).any() else ""
        raise InputError(f"{img_path}: imagery does not cover the LiDAR extent of {lidar_path.name} "
                         f"(covers {100 * share:.1f} % of its cells{nodata} < {100 * cfg.min_imagery_cover:.0f} %)")
    if share >= 1.0:
        return lidar, share, rgb
    # crop to the covered cells' bounding box; the rest of the LiDAR is outside the scene
    rows = np.flatnonzero(covered.any(axis=1))
    cols = np.flatnonzero(covered.any(axis=0))
    r0, r1, c0, c1 = int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1
    grid = lidar.grid.window(r0, c0, r1 - r0, c1 - c0)
    r = {k: np.ascontiguousarray(v[r0:r1, c0:c1]) for k, v in r.items()}
    rgb = np.ascontiguousarray(rgb[:, r0 * f:r1 * f, c0 * f:c1 * f])
    covered = covered[r0:r1, c0:c1]
    for name in LIDAR_RASTERS:
        r[name][~covered] = np.nan
    r["valid"][~covered] = 0
    if share < 0.99:  # an edge sliver (scan edges past the orthophoto) is not worth a warning
        warn.append(f"{scene_id}: imagery covers {100 * share:.1f} % of the LiDAR cells; scene cropped to "
                    f"it, {int((~covered).sum())} cells without imagery marked invalid")
    return replace(lidar, grid=grid, rasters=r), share, rgb


def scene_rgb(img_path: Path | None, grid: SceneGrid, factor: int) -> tuple[np.ndarray, np.ndarray]:
    """(3, H * factor, W * factor) uint8 imagery warped onto the scene (zeros without imagery), and its data mask."""
    if img_path is not None:
        return warp_imagery_with_mask(img_path, grid.scaled(factor), check=False)
    shape = (grid.height * factor, grid.width * factor)
    return np.zeros((3, *shape), np.uint8), np.zeros(shape, bool)


def scene_osm(scene_id: str, osm_path: Path | None, crs: Any, grid: SceneGrid,
              warn: list[str]) -> tuple[Any, dict[str, np.ndarray]]:
    """OSM features of the scene (None without a file) and their masks (zeros without a file)."""
    if osm_path is None:
        return None, {k: np.zeros(grid.shape, np.uint8) for k in OSM_MASKS}
    from lightning_trav.data.raw import osm

    features = osm.read_osm(osm_path, crs, grid.bounds)
    masks = osm.rasterize_osm(features, grid)
    if not any(m.any() for m in masks.values()):
        warn.append(f"{osm_path}: no road, track, path or water within the scene {scene_id} (an OSM file "
                    f"for another area?); its OSM masks are empty")
    return features, masks


@dataclass
class Labels:
    """What a scene's GPS traces give: kept drives, trajectory targets and their count raster."""

    traj_count: np.ndarray  # uint16 trajectories per cell
    trajs: list = field(default_factory=list)  # augmented start-goal windows (the targets)
    whole: list = field(default_factory=list)  # each kept trace whole
    dropped: list[dict] = field(default_factory=list)  # traces left out, with their reasons
    km: float = 0.0  # km of kept driving
    share_out: float | None = None  # share of kept driving outside the OSM buffer


def scene_seed(seed: int, scene_id: str) -> int:
    """Seed of a scene's trajectory augmentation: the run's seed and the scene id (order-free)."""
    return (seed * 1_000_003 + zlib.crc32(scene_id.encode())) % 2**32


def scene_labels(scene_id: str, trace_paths: list[Path], grid: SceneGrid, features: Any, cfg: PrepareConfig,
                 warn: list[str]) -> Labels:
    """Read and filter the scene's traces into trajectories (none without trace files)."""
    labels = Labels(np.zeros(grid.shape, np.uint16))
    if not trace_paths:
        return labels
    from lightning_trav.data.raw import rasterize, traces

    all_traces = [t for p in trace_paths for t in traces.read_traces(p)]
    tcfg = traces.TraceFilterConfig(**cfg.trace_filter)
    kept, labels.dropped = traces.filter_traces(all_traces, grid, tcfg)
    labels.whole = traces.traces_to_trajectories(kept, grid)
    labels.km = sum(t.length_m for t in labels.whole) / 1000.0
    labels.trajs = traces.augment_trajectories(kept, grid, np.random.default_rng(scene_seed(cfg.seed, scene_id)))
    labels.traj_count = rasterize.trajectory_count(labels.trajs, grid)
    if features is not None and labels.whole:
        s = traces.share_outside_osm(labels.whole, features)
        labels.share_out = None if s is None or not np.isfinite(s) else float(s)
    if not labels.trajs:
        warn.append(f"{scene_id}: all {len(all_traces)} traces were filtered out; scene marked unlabeled")
    return labels


def write_scene_files(out_dir: Path, scene_id: str, lidar: LidarGrid, masks: dict[str, np.ndarray],
                      rgb: np.ndarray, labels: Labels, with_traces: bool) -> None:
    """Create ``out_dir`` and write the scene's rasters (and trajectories when it has trace files)."""
    grid, r, factor = lidar.grid, lidar.rasters, lidar.factor
    out_dir.mkdir(parents=True, exist_ok=False)
    tags = {"scene": scene_id, "g_res": lidar.g_res}
    for name in LIDAR_RASTERS:
        write_geotiff(out_dir / f"{name}.tif", r[name], grid, nodata=float("nan"), band_names=[name], tags=tags)
    write_geotiff(out_dir / f"{VALID_FILE}.tif", r["valid"], grid, band_names=[VALID_FILE], tags=tags)
    for name in GROUND_RASTERS:
        write_geotiff(out_dir / f"{name}.tif", r[name], grid, nodata=float("nan"), band_names=[name], tags=tags)
    write_geotiff(out_dir / f"{GROUND_MASK}.tif", r[GROUND_MASK], grid, band_names=[GROUND_MASK], tags=tags)
    for name in OSM_MASKS:
        write_geotiff(out_dir / f"{name}.tif", masks[name].astype(np.uint8), grid, band_names=[name], tags=tags)
    write_geotiff(out_dir / f"{TRAJ_COUNT_FILE}.tif", labels.traj_count.astype(np.uint16), grid,
                  band_names=[TRAJ_COUNT_FILE])
    write_geotiff(out_dir / f"{RGB_FILE}.tif", rgb, grid.scaled(factor), band_names=["red", "green", "blue"],
                  tags={"scene": scene_id, "img_res": lidar.g_res / factor})
    if with_traces:
        from lightning_trav.data.raw import traces
        from lightning_trav.geo.geojson import write_geojson_lonlat

        # lon/lat for GIS tools, scene CRS in trajectories_utm.geojson for load_scene
        write_geojson_lonlat(out_dir / TRAJ_FILE, traces.trajectories_geojson(labels.trajs, lidar.crs), lidar.crs)
