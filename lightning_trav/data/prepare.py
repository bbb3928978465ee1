"""`prepare`: raw dataset layout -> one co-registered scene folder per stem, plus SCENES/index.json.

Per scene: LiDAR -> NAD83 UTM grid at G_res (from point density, or ``--g-res``), imagery warped
onto the same footprint at ``img_factor`` pixels per cell, OSM masks, filtered GPS traces ->
trajectories. Each scene is written into ``SCENES/.<id>.partial-<pid>`` and renamed into place
once complete, meta.json included, so an interrupted run leaves only finished scenes (and
hidden partial folders it removes on the next run) and a rerun skips finished scenes.

One run at a time writes a scenes root (``SCENES/.lightning_trav.lock``; a second run exits 2).
A scene records a fingerprint of its inputs (file names, sizes, mtimes) and options; a rerun
rebuilds a scene whose fingerprint changed or whose files are incomplete. A failing scene is
reported and the others finish; index.json lists every complete scene on disk, so a failed run
or a run over another raw folder never drops scenes prepared before.

A scene needs a point cloud; the modalities in ``--require`` must exist for a stem to become a
scene, the others are optional: missing imagery gives a zero RGB raster, missing OSM zero
masks, missing traces no trajectories (``labeled=false``); ``meta.extra["missing"]`` says which.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import math
import multiprocessing
import os
import sys
import traceback
import warnings
import zlib
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from lightning_trav import InputError
from lightning_trav.data.channels import LIDAR_RASTERS, OSM_MASKS, RGB_FILE, VALID_FILE
from lightning_trav.data.imagery import IMAGERY_SUFFIXES, coverage_mask, imagery_info, warp_imagery
from lightning_trav.data.lidar import (
    DENSITY_TILE_M,
    LIDAR_SUFFIXES,
    MIN_POINTS_PER_CELL,
    choose_g_res,
    point_density,
    read_lidar,
)
from lightning_trav.data.lidar_raster import MIN_CELL_POINTS, rasterize_points
from lightning_trav.data.scene import (
    TRAJ_COUNT_FILE,
    TRAJ_FILE,
    SceneMeta,
    check_scene_id,
    read_meta,
    scene_complete,
    write_index,
    write_meta,
)
from lightning_trav.data.sites import DEFAULT_SITE_RADIUS_KM, assign_sites, read_sites_file
from lightning_trav.geo.grid import SceneGrid
from lightning_trav.geo.raster_io import write_geotiff
from lightning_trav.output_dirs import (
    LOCK_NAME,
    folder_lock,
    remove_stale_partials,
    safe_join,
    staged_dir,
)

MODALITIES = ("lidar", "imagery", "osm", "traces")
FOLDERS = {"lidar": "pointcloud", "imagery": "geotiff", "osm": "OSM", "traces": "trajectories"}
OSM_SUFFIXES = (".gpkg", ".osm.gz", ".osm.bz2", ".osm.pbf", ".pbf", ".osm", ".geojson", ".json")
TRACE_SUFFIXES = (".kml", ".kmz", ".gpx")
SUFFIXES = {"lidar": LIDAR_SUFFIXES, "imagery": IMAGERY_SUFFIXES, "osm": OSM_SUFFIXES, "traces": TRACE_SUFFIXES}
MIN_IMAGERY_COVER = 0.75  # share of the LiDAR extent the imagery must cover (the scene is cropped to it)
# Largest raster (LiDAR cells, or imagery pixels) a scene may need: ~64 M cells is ~2 GB of
# float rasters; beyond it a typo (--g-res 1e-3) or stray far-away points would allocate
# hundreds of GB before failing.
MAX_SCENE_CELLS = 64_000_000
_NOT_IN_FINGERPRINT = ("require", "max_cells", "sites_file", "site_radius_km")  # options that do not change a scene's contents


@dataclass
class PrepareConfig:
    """Options of one `prepare` run (CLI flags)."""

    require: tuple[str, ...] = MODALITIES
    lidar_crs: str | None = None
    g_res: float | None = None  # None: from the point density
    min_points: int = MIN_POINTS_PER_CELL  # G_res rule: expected points per cell
    min_cell_points: int = MIN_CELL_POINTS  # a cell with fewer points is invalid
    img_res: float | None = None  # None: the source's ground resolution
    min_imagery_cover: float = MIN_IMAGERY_COVER
    seed: int = 0
    trace_filter: dict = field(default_factory=dict)  # TraceFilterConfig overrides
    max_cells: int = MAX_SCENE_CELLS  # largest scene raster (cells or imagery pixels)
    sites_file: Path | None = None  # stem -> site (data/sites.py); None: cluster the scene centres
    site_radius_km: float = DEFAULT_SITE_RADIUS_KM


def _finite_positive(value: float | None, flag: str) -> None:
    if value is not None and not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise InputError(f"{flag}: must be a positive finite number, got {value}")


def _check_trace_filter(overrides: dict) -> None:
    """InputError for an unknown TraceFilterConfig key or a value of the wrong type."""
    from lightning_trav.data.traces import TraceFilterConfig

    fields = {f.name: f for f in dataclasses.fields(TraceFilterConfig)}
    for key, value in overrides.items():
        if key not in fields:
            raise InputError(f"--trace-filter: unknown key {key!r} (choose from {', '.join(fields)})")
        default = fields[key].default
        if isinstance(default, str):
            ok = isinstance(value, str)
        elif isinstance(default, int):
            ok = isinstance(value, int) and not isinstance(value, bool)
        else:
            ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
        if not ok:
            want = type(default).__name__ if not isinstance(default, float) else "finite number"
            raise InputError(f"--trace-filter: {key}={value!r} is not a {want}")


def validate_config(cfg: PrepareConfig) -> None:
    """InputError naming the option for a value no scene could be built with."""
    bad = [m for m in cfg.require if m not in MODALITIES]
    if bad:
        raise InputError(f"--require: unknown modality {bad[0]!r} (choose from {', '.join(MODALITIES)})")
    _finite_positive(cfg.g_res, "--g-res")
    _finite_positive(cfg.img_res, "--img-res")
    _finite_positive(cfg.site_radius_km, "--site-radius-km")
    for flag, v in (("--min-points", cfg.min_points), ("--min-cell-points", cfg.min_cell_points),
                    ("--max-cells", cfg.max_cells)):
        if v < 1:
            raise InputError(f"{flag}: must be >= 1, got {v}")
    if not (math.isfinite(cfg.min_imagery_cover) and 0.0 <= cfg.min_imagery_cover <= 1.0):
        raise InputError(f"--min-imagery-cover: must be in [0, 1], got {cfg.min_imagery_cover}")
    _check_trace_filter(cfg.trace_filter)


def _check_size(path: Path, width: float, height: float, limit: int, what: str) -> None:
    """InputError when a raster of ``width`` x ``height`` would exceed ``limit`` cells."""
    if width * height > limit:
        raise InputError(f"{path}: the scene needs {what} of {width:.0f} x {height:.0f} = {width * height:.3g} cells "
                         f"(limit {limit:.3g}): stray far-away points or a too small --g-res? Crop the point "
                         f"cloud, or raise --g-res or --max-cells")


def scene_fingerprint(sources: dict[str, list[Path]], cfg: PrepareConfig) -> dict:
    """What a scene was built from: each input file's name, size and mtime, and the options."""
    inputs = {}
    for mod, paths in sorted(sources.items()):
        inputs[mod] = []
        for q in sorted(paths):
            st = Path(q).stat()
            inputs[mod].append([Path(q).name, st.st_size, st.st_mtime_ns])
    options = {k: v for k, v in asdict(cfg).items() if k not in _NOT_IN_FINGERPRINT}
    return json.loads(json.dumps({"inputs": inputs, "options": options}, sort_keys=True))


# ---------------------------------------------------------------------------------------------
# finding the scenes


def _stem(path: Path, suffixes: tuple[str, ...]) -> str | None:
    if path.name.startswith("."):  # hidden and temp files (e.g. a writer's .x.tmp.tif)
        return None
    name = path.name.lower()
    for s in sorted(suffixes, key=len, reverse=True):
        if name.endswith(s):
            return path.name[: -len(s)]
    return None


def _folder(raw: Path, name: str) -> Path | None:
    """Case-insensitive sub-folder of the raw root (``OSM`` / ``osm``)."""
    exact = raw / name
    if exact.is_dir():
        return exact
    for p in raw.iterdir():
        if p.is_dir() and p.name.lower() == name.lower():
            return p
    return None


def find_sources(raw: str | Path) -> dict[str, dict[str, list[Path]]]:
    """Scene stem -> modality -> files, from the raw layout (traces match ``<scene>*.kml|gpx``)."""
    raw = Path(raw)
    if not raw.is_dir():
        raise InputError(f"{raw}: raw data folder not found")
    found: dict[str, dict[str, list[Path]]] = {}
    for mod in ("lidar", "imagery", "osm"):
        d = _folder(raw, FOLDERS[mod])
        if d is None:
            continue
        for p in sorted(d.iterdir()):
            stem = _stem(p, SUFFIXES[mod]) if p.is_file() or p.is_symlink() else None
            if stem:
                found.setdefault(stem, {}).setdefault(mod, []).append(p)
    d = _folder(raw, FOLDERS["traces"])
    if d is not None:
        stems = sorted(found, key=len, reverse=True)
        for p in sorted(d.iterdir()):
            stem = _stem(p, TRACE_SUFFIXES)
            if not stem:
                continue
            # longest scene stem that prefixes the file name (scene "a1" must not take "a10_x.gpx")
            owner = next((s for s in stems if stem == s), None) or next((s for s in stems if stem.startswith(s)), None)
            if owner is not None:
                found[owner].setdefault("traces", []).append(p)
    return found


def find_scenes(raw: str | Path, require: tuple[str, ...]) -> tuple[dict[str, dict[str, list[Path]]], dict[str, list[str]]]:
    """Scenes with every required modality, and the stems left out with what they lack."""
    require = tuple(dict.fromkeys(("lidar", *require)))
    scenes, skipped = {}, {}
    for stem, mods in sorted(find_sources(raw).items()):
        missing = [m for m in require if m not in mods]
        (skipped.__setitem__(stem, missing) if missing else scenes.__setitem__(stem, mods))
    return scenes, skipped


# ---------------------------------------------------------------------------------------------
# one scene


def _one(paths: list[Path], mod: str, scene: str) -> Path:
    if len(paths) > 1:
        raise InputError(f"{paths[0].parent}: scene {scene} has several {mod} files ({', '.join(p.name for p in paths)})")
    return paths[0]


def _scene_seed(seed: int, scene_id: str) -> int:
    return (seed * 1_000_003 + zlib.crc32(scene_id.encode())) % 2**32


def build_scene(scene_id: str, sources: dict[str, list[Path]], out_dir: Path, cfg: PrepareConfig) -> SceneMeta:
    """Read, co-register and write one scene into ``out_dir`` (a fresh folder); returns its meta."""
    warn: list[str] = []
    lidar_path = _one(sources["lidar"], "lidar", scene_id)
    pts = read_lidar(lidar_path, cfg.lidar_crs)
    crs = pts.crs
    ext = pts.bounds

    # the imagery's resolution sets the cell size quantum; its footprint may crop the scene
    img_path = _one(sources["imagery"], "imagery", scene_id) if "imagery" in sources else None
    info = imagery_info(img_path) if img_path else None
    img_res = cfg.img_res or (info.res_m if info is not None else None)

    # before any grid-sized allocation (the density tiles are the first)
    _check_size(lidar_path, (ext[2] - ext[0]) / DENSITY_TILE_M + 1, (ext[3] - ext[1]) / DENSITY_TILE_M + 1,
                cfg.max_cells, f"{DENSITY_TILE_M:g} m density tiles")
    density = point_density(pts.x, pts.y)
    if density <= 0:
        raise InputError(f"{lidar_path}: no points inside the scene footprint")
    if cfg.g_res:
        g_res = float(cfg.g_res)
    else:
        g_res = choose_g_res(density, cfg.min_points, img_res)
    factor = max(1, round(g_res / img_res)) if img_res else 1
    img_res_eff = g_res / factor

    grid = SceneGrid.from_bounds(crs, *ext, g_res)
    _check_size(lidar_path, grid.width, grid.height, cfg.max_cells, f"LiDAR cells at G_res {g_res:.3g}")
    _check_size(lidar_path, grid.width * factor, grid.height * factor, cfg.max_cells,
                f"imagery pixels at x{factor} per cell")
    r = rasterize_points(pts.x, pts.y, pts.z, pts.intensity, grid, min_cell_points=cfg.min_cell_points)
    source_crs_name = pts.extra.get("source_crs_name")
    del pts
    share = None
    if info is not None:
        covered = coverage_mask(info, grid)
        occupied = r["count"] > 0
        share = float((covered & occupied).sum() / max(occupied.sum(), 1))
        if share < cfg.min_imagery_cover:
            raise InputError(f"{img_path}: imagery does not cover the LiDAR extent of {lidar_path.name} "
                             f"(covers {100 * share:.1f} % of its cells < {100 * cfg.min_imagery_cover:.0f} %)")
        if share < 1.0:
            # crop to the covered cells' bounding box; the rest of the LiDAR is outside the scene
            rows = np.flatnonzero(covered.any(axis=1))
            cols = np.flatnonzero(covered.any(axis=0))
            r0, r1, c0, c1 = int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1
            grid = grid.window(r0, c0, r1 - r0, c1 - c0)
            r = {k: np.ascontiguousarray(v[r0:r1, c0:c1]) for k, v in r.items()}
            covered = covered[r0:r1, c0:c1]
            for name in LIDAR_RASTERS:
                r[name][~covered] = np.nan
            r["valid"][~covered] = 0
            if share < 0.99:  # an edge sliver (scan edges past the orthophoto) is not worth a warning
                warn.append(f"{scene_id}: imagery covers {100 * share:.1f} % of the LiDAR cells; scene cropped to "
                            f"it, {int((~covered).sum())} cells without imagery marked invalid")
    n_points = int(r["count"].sum())
    valid = r["valid"].astype(bool)
    if not valid.any():
        raise InputError(f"{lidar_path}: no cell holds {cfg.min_cell_points} points at G_res {g_res:.3f} m")

    if info is not None:
        rgb = warp_imagery(img_path, grid.scaled(factor), check=False)
    else:
        rgb = np.zeros((3, grid.height * factor, grid.width * factor), np.uint8)

    features = None
    osm_path = _one(sources["osm"], "osm", scene_id) if "osm" in sources else None
    if osm_path is not None:
        from lightning_trav.data import osm

        features = osm.read_osm(osm_path, crs, grid.bounds)
        masks = osm.rasterize_osm(features, grid)
        if not any(m.any() for m in masks.values()):
            warn.append(f"{osm_path}: no road, track, path or water within the scene {scene_id} (an OSM file "
                        f"for another area?); its OSM masks are empty")
    else:
        masks = {k: np.zeros(grid.shape, np.uint8) for k in OSM_MASKS}

    dropped, trajs, whole, km, share_out = [], [], [], 0.0, None
    traj_count = np.zeros(grid.shape, np.uint16)
    trace_paths = sources.get("traces", [])
    if trace_paths:
        from lightning_trav.data import rasterize, traces

        all_traces = [t for p in trace_paths for t in traces.read_traces(p)]
        tcfg = traces.TraceFilterConfig(**cfg.trace_filter)
        kept, dropped = traces.filter_traces(all_traces, grid, tcfg)
        whole = traces.traces_to_trajectories(kept, grid)
        km = sum(t.length_m for t in whole) / 1000.0
        trajs = traces.augment_trajectories(kept, grid, np.random.default_rng(_scene_seed(cfg.seed, scene_id)))
        traj_count = rasterize.trajectory_count(trajs, grid)
        if features is not None and whole:
            s = traces.share_outside_osm(whole, features)
            share_out = None if s is None or not np.isfinite(s) else float(s)
        if not trajs:
            warn.append(f"{scene_id}: all {len(all_traces)} traces were filtered out; scene marked unlabeled")

    # ---- write (the caller renames out_dir into place)
    out_dir.mkdir(parents=True, exist_ok=False)
    tags = {"scene": scene_id, "g_res": g_res}
    for name in LIDAR_RASTERS:
        write_geotiff(out_dir / f"{name}.tif", r[name], grid, nodata=float("nan"), band_names=[name], tags=tags)
    write_geotiff(out_dir / f"{VALID_FILE}.tif", r["valid"], grid, band_names=[VALID_FILE], tags=tags)
    for name in OSM_MASKS:
        write_geotiff(out_dir / f"{name}.tif", masks[name].astype(np.uint8), grid, band_names=[name], tags=tags)
    write_geotiff(out_dir / f"{TRAJ_COUNT_FILE}.tif", traj_count.astype(np.uint16), grid, band_names=[TRAJ_COUNT_FILE])
    write_geotiff(out_dir / f"{RGB_FILE}.tif", rgb, grid.scaled(factor), band_names=["red", "green", "blue"],
                  tags={"scene": scene_id, "img_res": img_res_eff})
    if trace_paths:
        from lightning_trav.data import traces
        from lightning_trav.geo.geojson import write_geojson_lonlat

        # lon/lat for GIS tools, scene CRS in trajectories_utm.geojson for load_scene
        write_geojson_lonlat(out_dir / TRAJ_FILE, traces.trajectories_geojson(trajs, crs), crs)

    missing = [m for m in MODALITIES if m not in sources]
    meta = SceneMeta(
        scene_id=scene_id,
        grid=grid.to_dict(),
        img_res=float(img_res_eff),
        img_factor=int(factor),
        g_res=float(g_res),
        point_density=round(float(density), 4),
        n_points=int(n_points),
        height_offset=float(np.median(r["height"][valid])),
        labeled=bool(trajs),
        n_trajectories=len(trajs),
        km_driven=round(float(km), 4),
        share_outside_osm=share_out,
        traces_kept=[{"file": w.source, "name": w.meta.get("trace", w.id), "length_m": round(float(w.length_m), 2)}
                     for w in whole],
        traces_dropped=[{**d, "file": Path(d["file"]).name} for d in dropped],
        sources={m: str(_one(p, m, scene_id)) if m != "traces" else [str(q) for q in p] for m, p in sources.items()},
        extra={
            "missing": missing,
            "warnings": warn,
            "voxel": g_res * 0.25,
            "min_cell_points": cfg.min_cell_points,
            "min_points_rule": cfg.min_points,
            "g_res_from": "override" if cfg.g_res else "density",
            "valid_share": round(float(valid.mean()), 4),
            "imagery_cover": None if share is None else round(share, 4),
            "source_crs": source_crs_name,
            "imagery_crs": info.crs.to_wkt() if info is not None else None,
            "imagery_src_res_m": info.res_m if info is not None else None,
        },
    )
    write_meta(out_dir, meta)
    return meta


def _worker_init(threads: int) -> None:
    import numba

    numba.set_num_threads(max(1, threads))
    warnings.simplefilter("ignore", category=RuntimeWarning)


def prepare_scene(scene_id: str, sources: dict[str, list[Path]], out_root: str | Path, cfg: PrepareConfig) -> SceneMeta:
    """Build one scene into ``out_root/<scene_id>`` as a whole (staging folder, then rename)."""
    final = safe_join(out_root, scene_id)
    with staged_dir(final, create=False) as tmp:
        meta = build_scene(scene_id, sources, tmp, cfg)
        meta.extra["fingerprint"] = scene_fingerprint(sources, cfg)
        write_meta(tmp, meta)
    return meta


def _serial_jobs(jobs: list[tuple[str, tuple]]):
    """The in-process counterpart of ``prepare_workers.run_jobs``: one outcome per scene."""
    from lightning_trav.cli_errors import user_error
    from lightning_trav.data.prepare_workers import Outcome

    for key, args in jobs:
        try:
            yield Outcome(key, value=prepare_scene(*args))
        except InputError as exc:
            yield Outcome(key, error=str(exc))
        except Exception as exc:  # noqa: BLE001 - isolated per scene, reported with its traceback
            msg = user_error(exc)
            yield Outcome(key, error=msg) if msg is not None else Outcome(key, bug=traceback.format_exc())


# ---------------------------------------------------------------------------------------------
# the dataset


@dataclass
class PrepareResult:
    """Outcome of a `prepare` run."""

    metas: list[SceneMeta]
    errors: dict[str, str]  # scene -> one-line error
    skipped_done: list[str]  # already finished before this run
    left_out: dict[str, list[str]]  # stems without every required modality
    totals: dict
    bugs: dict[str, str] = field(default_factory=dict)  # scene -> traceback of an unexpected exception
    index: list[dict] = field(default_factory=list)  # index.json entries written (every scene on disk)


def dataset_totals(metas: list[SceneMeta]) -> dict:
    """Scenes, area (km^2, valid cells), km of kept driving, share of driving outside the OSM buffer."""
    area = sum(m.extra.get("valid_share", 1.0) * m.grid["width"] * m.grid["height"] * m.g_res**2 for m in metas) / 1e6
    km = sum(m.km_driven for m in metas)
    with_share = [(m.share_outside_osm, m.km_driven) for m in metas if m.share_outside_osm is not None and m.km_driven > 0]
    wkm = sum(k for _, k in with_share)
    share = sum(s * k for s, k in with_share) / wkm if wkm > 0 else None
    return {
        "scenes": len(metas),
        "labeled": sum(bool(m.labeled) for m in metas),
        "area_km2": round(area, 4),
        "km_driven": round(km, 3),
        "share_outside_osm": None if share is None else round(share, 4),
        "trajectories": sum(m.n_trajectories for m in metas),
    }


def _index_entry(folder: str, m: SceneMeta) -> dict:
    g = m.scene_grid
    return {"id": m.scene_id, "path": folder, "bounds": list(g.bounds), "crs": g.crs.to_string(),
            "labeled": bool(m.labeled), "site": m.site}


def _record_sites(out: Path, metas: list[SceneMeta], site_map: dict | None, radius_km: float, source) -> None:
    """Set each scene's site (file, else clustering over every scene of the folder) in meta.json."""
    if not metas:
        return
    sites = assign_sites({m.scene_id: m.grid for m in metas}, site_map, radius_km, str(source))
    for m in metas:  # a rerun that adds scenes may merge clusters: rewrite what changed
        if m.site != sites[m.scene_id]:
            m.site = sites[m.scene_id]
            write_meta(out / m.scene_id, m)


def disk_index(out: Path) -> list[dict]:
    """index.json entries of every complete scene folder under ``out`` (earlier runs' included)."""
    entries = []
    for d in sorted(out.iterdir()):
        if d.name.startswith(".") or not d.is_dir() or not scene_complete(d):
            continue
        entries.append(_index_entry(d.name, read_meta(d)))
    return entries


def _is_current(scene_dir: Path, sources: dict[str, list[Path]], cfg: PrepareConfig) -> SceneMeta | None:
    """The scene's meta when it is complete and was built from these inputs and options."""
    if not scene_complete(scene_dir):
        return None
    meta = read_meta(scene_dir)
    return meta if meta.extra.get("fingerprint") == scene_fingerprint(sources, cfg) else None


def _pool_context():
    # not fork: numba's threading layer in this process is not fork-safe; a fork server that
    # has imported this module once forks the workers cheaply (spawn where there is none)
    if "forkserver" in multiprocessing.get_all_start_methods():
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(["lightning_trav.data.forkserver_tether", __name__])
        return ctx
    return multiprocessing.get_context("spawn")


def prepare(raw: str | Path, out: str | Path, cfg: PrepareConfig | None = None, workers: int = 1,
            progress: bool = True) -> PrepareResult:
    """Prepare every scene of a raw folder into ``out`` (skipping current ones) and write index.json."""
    from lightning_trav.data.prepare_workers import run_jobs, terminate_on_sigterm

    cfg = cfg or PrepareConfig()
    validate_config(cfg)
    if workers < 1:
        raise InputError(f"--workers: must be >= 1, got {workers}")
    raw, out = Path(raw), Path(out)
    site_map = read_sites_file(cfg.sites_file) if cfg.sites_file is not None else None  # bad file: fail first
    scenes, left_out = find_scenes(raw, cfg.require)
    if site_map is not None:
        assign_sites(dict.fromkeys(scenes), site_map, source=str(cfg.sites_file))  # a scene without a site
    if not scenes:
        have = sorted({m for mods in find_sources(raw).values() for m in mods})
        raise InputError(f"{raw}: no scene has all of {', '.join(('lidar', *cfg.require))!s} "
                         f"(found modalities: {', '.join(have) or 'none'}; expected folders "
                         f"{', '.join(FOLDERS.values())})")
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    errors: dict[str, str] = {}
    bugs: dict[str, str] = {}
    metas: dict[str, SceneMeta] = {}
    with folder_lock(out / LOCK_NAME, out, "prepare"), terminate_on_sigterm():
        remove_stale_partials(out)  # left by interrupted runs (a live writer's are kept)
        done, todo = [], []
        for sid, src in scenes.items():
            try:
                check_scene_id(sid, src["lidar"][0])
            except InputError as exc:
                errors[sid] = str(exc)
                continue
            meta = _is_current(out / sid, src, cfg)
            if meta is not None:
                metas[sid] = meta
                done.append(sid)
            else:
                todo.append((sid, (sid, src, out, cfg)))
        from tqdm import tqdm

        bar = tqdm(total=len(todo), desc="prepare", unit="scene", disable=not progress or not todo, file=sys.stderr)
        if workers <= 1 or len(todo) <= 1:
            outcomes = _serial_jobs(todo)
        else:
            threads = max(1, (os.cpu_count() or 1) // workers)
            outcomes = run_jobs(todo, prepare_scene, workers, _pool_context(), init=_worker_init, initargs=(threads,))
        with contextlib.closing(outcomes):
            for o in outcomes:
                if o.value is not None:
                    metas[o.key] = o.value
                elif o.bug is not None:
                    bugs[o.key] = o.bug
                else:
                    errors[o.key] = o.error
                bar.update(1)
        bar.close()
        _record_sites(out, [metas[s] for s in sorted(metas)], site_map, cfg.site_radius_km, cfg.sites_file)
        index = disk_index(out)
        write_index(out, index)
    ordered = [metas[s] for s in sorted(metas)]
    return PrepareResult(ordered, errors, done, left_out, dataset_totals(ordered), bugs, index)


def _parse_require(text: str) -> tuple[str, ...]:
    mods = tuple(m.strip().lower() for m in text.split(",") if m.strip())
    alias = {"pointcloud": "lidar", "geotiff": "imagery", "trajectories": "traces", "gps": "traces"}
    return tuple(alias.get(m, m) for m in mods)


def _parse_kv(items: list[str]) -> dict:
    out = {}
    for it in items:
        if "=" not in it:
            raise InputError(f"--trace-filter: expected KEY=VALUE, got {it!r}")
        k, v = it.split("=", 1)
        try:
            out[k.strip()] = json.loads(v)
        except json.JSONDecodeError:
            out[k.strip()] = v
    return out


def build_parser() -> argparse.ArgumentParser:
    """Argparse for `prepare`."""
    p = argparse.ArgumentParser(prog="prepare", description=__doc__.splitlines()[0])
    p.add_argument("--raw", required=True, type=Path, help="raw folder: pointcloud/ geotiff/ OSM/ trajectories/")
    p.add_argument("--out", required=True, type=Path, help="scenes root (one folder per scene + index.json)")
    p.add_argument("--workers", type=int, default=1, help="scenes prepared in parallel (processes)")
    p.add_argument("--require", default=",".join(MODALITIES),
                   help="modalities a stem needs to become a scene (lidar always); others optional")
    p.add_argument("--lidar-crs", default=None, help="CRS of the point clouds (EPSG:2992, WKT...), overrides the header")
    p.add_argument("--g-res", type=float, default=None, help="LiDAR cell size in metres (default: from point density)")
    p.add_argument("--min-points", type=int, default=MIN_POINTS_PER_CELL,
                   help="G_res rule: expected LiDAR points per cell (default 15)")
    p.add_argument("--min-cell-points", type=int, default=MIN_CELL_POINTS,
                   help="points a cell needs to be valid (default 5)")
    p.add_argument("--img-res", type=float, default=None, help="imagery resolution in metres (default: the source's)")
    p.add_argument("--min-imagery-cover", type=float, default=MIN_IMAGERY_COVER,
                   help="share of the LiDAR extent the imagery must cover (default 0.75)")
    p.add_argument("--seed", type=int, default=0, help="seed of the trajectory augmentation")
    p.add_argument("--max-cells", type=int, default=MAX_SCENE_CELLS,
                   help=f"largest scene raster in cells or imagery pixels (default {MAX_SCENE_CELLS:.0e})")
    p.add_argument("--trace-filter", action="append", default=[], metavar="KEY=VALUE",
                   help="override a TraceFilterConfig threshold, e.g. min_vehicle_speed=2.5 (repeatable)")
    p.add_argument("--sites", type=Path, default=None, metavar="FILE",
                   help="scene stem -> site: CSV 'stem,site' rows or JSON {stem: site} (default: cluster scene centres)")
    p.add_argument("--site-radius-km", type=float, default=DEFAULT_SITE_RADIUS_KM,
                   help="without --sites: scenes whose centres lie within this distance are one site (default 20)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def _run(args: argparse.Namespace) -> int:
    cfg = PrepareConfig(
        require=_parse_require(args.require), lidar_crs=args.lidar_crs, g_res=args.g_res,
        min_points=args.min_points, min_cell_points=args.min_cell_points, img_res=args.img_res,
        min_imagery_cover=args.min_imagery_cover, seed=args.seed, trace_filter=_parse_kv(args.trace_filter),
        max_cells=args.max_cells, sites_file=args.sites, site_radius_km=args.site_radius_km,
    )
    res = prepare(args.raw, args.out, cfg, workers=args.workers, progress=not args.no_progress)
    for m in res.metas:
        for w in m.extra.get("warnings", []):
            if m.scene_id not in res.skipped_done:
                print(f"warning: {w}", file=sys.stderr)
    for stem, missing in res.left_out.items():
        print(f"note: {stem}: skipped, no {', '.join(missing)}", file=sys.stderr)
    t = res.totals
    share = "n/a" if t["share_outside_osm"] is None else f"{100 * t['share_outside_osm']:.1f} %"
    print(f"prepared {t['scenes']} scenes ({len(res.skipped_done)} already done, {t['labeled']} labeled) in {args.out}: "
          f"{t['area_km2']:.3f} km2 of valid cells, {t['km_driven']:.2f} km of kept driving, {t['trajectories']} trajectories, "
          f"{share} of driving outside the 5 m OSM buffer")
    for m in res.metas:
        print(f"  {m.scene_id}: {m.grid['width']}x{m.grid['height']} cells at G_res {m.g_res:.4f} m, "
              f"imagery x{m.img_factor} ({m.img_res:.4f} m), {m.point_density:.2f} pts/m2, "
              f"{m.n_trajectories} trajectories")
    if len(res.index) != len(res.metas):
        print(f"index.json lists {len(res.index)} scenes in {args.out}", file=sys.stderr)
    for err in res.errors.values():
        print(f"error: {err}", file=sys.stderr)
    for sid, tb in res.bugs.items():
        print(f"bug: scene {sid} failed with an unexpected exception (please report it):\n{tb}", file=sys.stderr)
    return 1 if res.bugs else 2 if res.errors else 0


def cli(argv: list[str] | None = None) -> int:
    """`python -m lightning_trav prepare ...`; returns the exit code (2 bad input, 1 a bug in a scene)."""
    from lightning_trav.cli_errors import run_cli

    args = build_parser().parse_args(argv)
    return run_cli(lambda: _run(args))


if __name__ == "__main__":
    raise SystemExit(cli())
