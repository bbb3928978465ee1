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

import contextlib
import multiprocessing
import os
import sys
import traceback
import warnings
from dataclasses import dataclass, field
from pathlib import Path

from lightning_trav import InputError
from lightning_trav.data.prepare.build_scene import prepare_scene
from lightning_trav.data.prepare.config import PrepareConfig, scene_fingerprint, validate_config
from lightning_trav.data.prepare.sites import assign_sites, read_sites_file
from lightning_trav.data.prepare.sources import FOLDERS, Sources, find_scenes, find_sources
from lightning_trav.data.scene import SceneMeta, check_scene_id, read_meta, scene_complete, write_index, write_meta
from lightning_trav.output_dirs import LOCK_NAME, folder_lock, remove_stale_partials


def _worker_init(threads: int) -> None:
    import numba

    numba.set_num_threads(max(1, threads))
    warnings.simplefilter("ignore", category=RuntimeWarning)


def _serial_jobs(jobs: list[tuple[str, tuple]]):
    """The in-process counterpart of ``prepare_workers.run_jobs``: one outcome per scene."""
    from lightning_trav.cli_errors import user_error
    from lightning_trav.data.prepare.workers import Outcome

    for key, args in jobs:
        try:
            yield Outcome(key, value=prepare_scene(*args))
        except InputError as exc:
            yield Outcome(key, error=str(exc))
        except Exception as exc:  # noqa: BLE001 - isolated per scene, reported with its traceback
            msg = user_error(exc)
            yield Outcome(key, error=msg) if msg is not None else Outcome(key, bug=traceback.format_exc())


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
    with_share = [(m.share_outside_osm, m.km_driven) for m in metas
                  if m.share_outside_osm is not None and m.km_driven > 0]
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


def _is_current(scene_dir: Path, sources: Sources, cfg: PrepareConfig) -> SceneMeta | None:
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
        ctx.set_forkserver_preload(["lightning_trav.data.prepare.forkserver_tether", __name__])
        return ctx
    return multiprocessing.get_context("spawn")


def prepare(raw: str | Path, out: str | Path, cfg: PrepareConfig | None = None, workers: int = 1,
            progress: bool = True) -> PrepareResult:
    """Prepare every scene of a raw folder into ``out`` (skipping current ones) and write index.json."""
    from lightning_trav.data.prepare.workers import run_jobs, terminate_on_sigterm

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
