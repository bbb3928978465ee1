"""One scene of `prepare`: its steps in order (``build_scene``), its meta.json, staged into place."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lightning_trav import InputError
from lightning_trav.data.prepare.config import MODALITIES, PrepareConfig, scene_fingerprint
from lightning_trav.data.prepare.sources import Sources, one_file
from lightning_trav.data.prepare.steps import (
    Labels,
    LidarGrid,
    crop_to_imagery,
    lidar_grid,
    scene_labels,
    scene_osm,
    scene_rgb,
    write_scene_files,
)
from lightning_trav.data.raw.imagery import ImageryInfo, imagery_info
from lightning_trav.data.raw.lidar import read_lidar
from lightning_trav.data.scene import SceneMeta, write_meta
from lightning_trav.output_dirs import safe_join, staged_dir


def build_scene(scene_id: str, sources: Sources, out_dir: Path, cfg: PrepareConfig) -> SceneMeta:
    """Read, co-register and write one scene into ``out_dir`` (a fresh folder); returns its meta."""
    warn: list[str] = []
    lidar_path = one_file(sources["lidar"], "lidar", scene_id)
    pts = read_lidar(lidar_path, cfg.lidar_crs)
    # the imagery's resolution sets the cell size quantum; its footprint may crop the scene
    img_path = one_file(sources["imagery"], "imagery", scene_id) if "imagery" in sources else None
    info = imagery_info(img_path) if img_path else None
    lidar = lidar_grid(pts, lidar_path, cfg.img_res or (info.res_m if info is not None else None), cfg)
    del pts
    share = None
    # warped before the crop: the pixels without data (NaN, nodata) crop the scene like its edges
    rgb, has_data = scene_rgb(img_path, lidar.grid, lidar.factor)
    if info is not None:
        lidar, share, rgb = crop_to_imagery(scene_id, lidar, info, img_path, lidar_path, cfg, warn, rgb, has_data)
    del has_data
    if not lidar.rasters["valid"].astype(bool).any():
        raise InputError(f"{lidar_path}: no cell holds {cfg.min_cell_points} points at G_res {lidar.g_res:.3f} m")
    osm_path = one_file(sources["osm"], "osm", scene_id) if "osm" in sources else None
    features, masks = scene_osm(scene_id, osm_path, lidar.crs, lidar.grid, warn)
    trace_paths = sources.get("traces", [])
    labels = scene_labels(scene_id, trace_paths, lidar.grid, features, cfg, warn)
    write_scene_files(out_dir, scene_id, lidar, masks, rgb, labels, bool(trace_paths))
    meta = scene_meta(scene_id, sources, cfg, lidar, info, share, labels, warn)
    write_meta(out_dir, meta)
    return meta


def scene_meta(scene_id: str, sources: Sources, cfg: PrepareConfig, lidar: LidarGrid, info: ImageryInfo | None,
               share: float | None, labels: Labels, warn: list[str]) -> SceneMeta:
    """The scene's meta.json record: grid, resolutions, what was kept and dropped, and how it was built."""
    r, g_res = lidar.rasters, lidar.g_res
    valid = r["valid"].astype(bool)
    return SceneMeta(
        scene_id=scene_id,
        grid=lidar.grid.to_dict(),
        img_res=float(g_res / lidar.factor),
        img_factor=int(lidar.factor),
        g_res=float(g_res),
        point_density=round(float(lidar.density), 4),
        n_points=int(r["count"].sum()),
        height_offset=float(np.median(r["height"][valid])),
        labeled=bool(labels.trajs),
        n_trajectories=len(labels.trajs),
        km_driven=round(float(labels.km), 4),
        share_outside_osm=labels.share_out,
        traces_kept=[{"file": w.source, "name": w.meta.get("trace", w.id), "length_m": round(float(w.length_m), 2)}
                     for w in labels.whole],
        traces_dropped=[{**d, "file": Path(d["file"]).name} for d in labels.dropped],
        sources={m: str(one_file(p, m, scene_id)) if m != "traces" else [str(q) for q in p]
                 for m, p in sources.items()},
        extra={
            "missing": [m for m in MODALITIES if m not in sources],
            "warnings": warn,
            "voxel": g_res * 0.25,
            "min_cell_points": cfg.min_cell_points,
            "min_points_rule": cfg.min_points,
            "g_res_from": "override" if cfg.g_res else "density",
            "valid_share": round(float(valid.mean()), 4),
            "imagery_cover": None if share is None else round(share, 4),
            "source_crs": lidar.source_crs_name,
            "imagery_crs": info.crs.to_wkt() if info is not None else None,
            "imagery_src_res_m": info.res_m if info is not None else None,
        },
        ground=ground_record(lidar),
    )


def ground_record(lidar: LidarGrid) -> dict:
    """meta.json's "ground" block, its shares recomputed on the (possibly cropped) scene grid."""
    r = lidar.rasters
    inside = np.isfinite(r["dtm"])
    return {**lidar.ground, "filled_share": round(float(r["dtm_filled"][inside].mean()) if inside.any() else 0.0, 4),
            "dtm_cells": int(inside.sum())}


def prepare_scene(scene_id: str, sources: Sources, out_root: str | Path, cfg: PrepareConfig) -> SceneMeta:
    """Build one scene into ``out_root/<scene_id>`` as a whole (staging folder, then rename)."""
    final = safe_join(out_root, scene_id)
    with staged_dir(final, create=False) as tmp:
        meta = build_scene(scene_id, sources, tmp, cfg)
        meta.extra["fingerprint"] = scene_fingerprint(sources, cfg)
        write_meta(tmp, meta)
    return meta
