"""Ground model benchmark: DTM error against the synthetic truth, ground filter candidates, prepare time.

Builds (or reuses, ``--raw``) a synthetic world twice from one seed: as surveyed (ASPRS classes)
and with the classes erased (``synth --unclassified``: the same clouds, every point class 1),
prepares both, and prints

1. DTM RMSE (m) against the true terrain (truth/<id>_dem.tif, bilinear at the cell centres)
   on cells with at most 1 m of true relief in their 3x3 neighbourhood, in the open and under
   tree canopy (truth/<id>_landcover.tif codes 0 and 1), beside the mean-height raster
   (height.tif, what every LiDAR raster was computed from before) read as ground;
2. the ground filter candidates on the unclassified clouds: the SMRF of data/ground/filter.py
   and, when the package is importable, the cloth simulation filter (PyPI
   ``cloth-simulation-filter``), each through the same per-cell DTM, with their time;
3. ``prepare`` time per scene (one worker) with the ground model, the ground step's time and
   share, and the time without it (the rest of prepare, the same run).

    .venv/bin/python benchmarks/bench_ground.py [--scenes 2] [--seed 101] [--raw DIR] [--no-csf]

Targets (issue "A ground model from the LiDAR"): classified <= 0.15 m open / <= 0.5 m forest;
filter alone <= 0.3 m / <= 1.0 m; prepare time <= 1.5x today's.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from lightning_trav.geo.grid import SceneGrid
from lightning_trav.geo.raster_io import read_geotiff

OPEN, CANOPY, WATER = 0, 1, 2  # synth truth land cover codes (lightning_trav/synth/world.py)
MAX_RELIEF_M = 1.0


def sample_truth(truth: np.ndarray, tgrid: SceneGrid, grid: SceneGrid, nearest: bool = False) -> np.ndarray:
    """A truth raster at ``grid``'s cell centres (bilinear, or the nearest truth cell)."""
    rows, cols = np.mgrid[0:grid.height, 0:grid.width]
    x, y = grid.cell_to_world(rows, cols)
    r, c = tgrid.world_to_pixel(x, y)
    if nearest:
        ri = np.clip(np.floor(r).astype(int), 0, tgrid.height - 1)
        ci = np.clip(np.floor(c).astype(int), 0, tgrid.width - 1)
        return truth[ri, ci]
    r = np.clip(r - 0.5, 0, tgrid.height - 1.001)
    c = np.clip(c - 0.5, 0, tgrid.width - 1.001)
    r0, c0 = r.astype(int), c.astype(int)
    tr, tc = r - r0, c - c0
    t = truth.astype(np.float64)
    return ((t[r0, c0] * (1 - tc) + t[r0, c0 + 1] * tc) * (1 - tr)
            + (t[r0 + 1, c0] * (1 - tc) + t[r0 + 1, c0 + 1] * tc) * tr)


def truth_on(raw: Path, sid: str, grid: SceneGrid) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """True ground, land cover and the <= 1 m relief mask on ``grid``."""
    from scipy import ndimage

    dem, tg = read_geotiff(raw / "truth" / f"{sid}_dem.tif")
    cover, cg = read_geotiff(raw / "truth" / f"{sid}_landcover.tif")
    g = sample_truth(dem, tg, grid)
    lc = sample_truth(cover, cg, grid, nearest=True)
    relief = ndimage.maximum_filter(g, 3, mode="nearest") - ndimage.minimum_filter(g, 3, mode="nearest")
    return g, lc, relief <= MAX_RELIEF_M


def rmse_by_cover(dtm: np.ndarray, g: np.ndarray, lc: np.ndarray, flat: np.ndarray) -> dict[str, tuple[float, int]]:
    """{"open" | "forest": (sum of squared errors, cells)} over flat cells with a finite dtm."""
    out = {}
    for name, code in (("open", OPEN), ("forest", CANOPY)):
        m = flat & (lc == code) & np.isfinite(dtm)
        out[name] = (float(np.sum((dtm[m] - g[m]) ** 2)), int(m.sum()))
    return out


def _merge(acc: dict, add: dict) -> None:
    for k, (s, n) in add.items():
        a = acc.setdefault(k, [0.0, 0])
        a[0] += s
        a[1] += n


def _rmse(acc: dict, k: str) -> str:
    s, n = acc.get(k, (0.0, 0))
    return f"{np.sqrt(s / n):7.3f}" if n else "    n/a"


def synth(out: Path, scenes: int, seed: int, unclassified: bool) -> None:
    """Run ``synth`` into ``out`` unless it already holds a world."""
    if (out / "truth" / "world.json").exists():
        return
    argv = [sys.executable, "-m", "lightning_trav", "synth", "--out", str(out), "--scenes", str(scenes),
            "--seed", str(seed), "--workers", "1", "--quiet", *(["--unclassified"] if unclassified else [])]
    subprocess.run(argv, check=True)


def timed_prepare(raw: Path, out: Path) -> tuple[float, float, int]:
    """Prepare ``raw`` into ``out`` with one worker: (total s, ground step s incl. its files, scenes)."""
    from lightning_trav.data.channels import GROUND_MASK, GROUND_RASTERS
    from lightning_trav.data.prepare import steps as prepare_steps
    from lightning_trav.data.prepare.config import PrepareConfig
    from lightning_trav.data.prepare.pipeline import prepare

    spent = [0.0]
    model, write = prepare_steps.ground_model, prepare_steps.write_geotiff
    ground_files = {f"{n}.tif" for n in (*GROUND_RASTERS, GROUND_MASK)}

    def timed_model(*a, **k):
        t = time.perf_counter()
        try:
            return model(*a, **k)
        finally:
            spent[0] += time.perf_counter() - t

    def timed_write(path, *a, **k):
        t = time.perf_counter()
        try:
            return write(path, *a, **k)
        finally:
            if Path(path).name in ground_files:
                spent[0] += time.perf_counter() - t

    prepare_steps.ground_model, prepare_steps.write_geotiff = timed_model, timed_write
    try:
        t0 = time.perf_counter()
        res = prepare(raw, out, PrepareConfig(), workers=1, progress=False)
        total = time.perf_counter() - t0
    finally:
        prepare_steps.ground_model, prepare_steps.write_geotiff = model, write
    return total, spent[0], len(res.metas)


def csf_ground(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray | None:
    """Ground mask by the cloth simulation filter (None when the package is not installed)."""
    try:
        import CSF  # noqa: N813 - the package's module name
    except ImportError:
        return None
    csf = CSF.CSF()
    csf.params.bSloopSmooth = True
    csf.params.cloth_resolution = 1.0
    csf.params.rigidness = 2
    csf.params.class_threshold = 0.4
    csf.params.interations = 300
    x0, y0, z0 = x.min(), y.min(), z.min()
    csf.setPointCloud(np.stack([x - x0, y - y0, z - z0], axis=1))
    ground, off = CSF.VecInt(), CSF.VecInt()
    csf.do_filtering(ground, off, exportCloth=False)
    mask = np.zeros(x.shape[0], bool)
    mask[np.asarray(ground, np.int64)] = True
    return mask


def candidates(raw_u: Path, scenes_u: Path, raw_truth: Path, use_csf: bool) -> dict[str, dict]:
    """DTM RMSE and time of each filter on the unclassified clouds, on the prepared scenes' grids."""
    from lightning_trav.data.ground.filter import smrf_ground
    from lightning_trav.data.ground.model import WATER_CLASS, ground_rasters
    from lightning_trav.data.raw.lidar import read_lidar
    from lightning_trav.data.scene import read_meta

    filters = {"smrf": lambda p, grid: smrf_ground(p.x, p.y, p.z, grid)}
    if use_csf:
        filters["csf"] = lambda p, grid: csf_ground(p.x, p.y, p.z)
    out: dict[str, dict] = {}
    for meta_path in sorted(scenes_u.glob("*/meta.json")):
        meta = read_meta(meta_path.parent)
        grid = meta.scene_grid
        pts = read_lidar(raw_u / "pointcloud" / f"{meta.scene_id}.laz")
        g, lc, flat = truth_on(raw_truth, meta.scene_id, grid)
        for name, fn in filters.items():
            t = time.perf_counter()
            mask = fn(pts, grid)
            dt = time.perf_counter() - t
            if mask is None:
                continue
            r, _ = ground_rasters(pts.x, pts.y, pts.z, mask, pts.first_return, pts.classification == WATER_CLASS, grid)
            acc = out.setdefault(name, {"time": 0.0, "n": 0})
            acc["time"] += dt
            acc["n"] += 1
            _merge(acc, rmse_by_cover(r["dtm"], g, lc, flat))
    return out


def main() -> None:
    """Synthesise, prepare, evaluate, print the tables."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=2)
    ap.add_argument("--seed", type=int, default=101, help="world seed (an independent world: not the tests')")
    ap.add_argument("--raw", type=Path, default=None, help="reuse this folder (RAW and RAW_unclassified)")
    ap.add_argument("--no-csf", action="store_true", help="skip the cloth simulation filter candidate")
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="bench_ground_"))
    raw = args.raw or work / "raw"
    raw_u = raw.parent / (raw.name + "_unclassified")
    synth(raw, args.scenes, args.seed, False)
    synth(raw_u, args.scenes, args.seed, True)
    timed_prepare(raw, work / "warmup")  # imports, numba's cache and the file cache: not in the first row's time
    rows = {}
    for label, src in (("classified", raw), ("unclassified", raw_u)):
        out = work / f"scenes_{label}"
        total, ground_s, n = timed_prepare(src, out)
        acc_dtm: dict = {}
        acc_h: dict = {}
        wet = [0.0, 0, 0, 0]  # evidence sum on water, water cells, land cells > 0.5, land cells
        for meta_path in sorted(out.glob("*/meta.json")):
            sdir = meta_path.parent
            dtm, grid = read_geotiff(sdir / "dtm.tif")
            height, _ = read_geotiff(sdir / "height.tif")
            g, lc, flat = truth_on(src, sdir.name, grid)
            _merge(acc_dtm, rmse_by_cover(dtm, g, lc, flat))
            _merge(acc_h, rmse_by_cover(height, g, lc, flat))
            ev, _ = read_geotiff(sdir / "water_evidence.tif")
            ok = np.isfinite(ev)
            wet[0] += float(ev[ok & (lc == WATER)].sum())
            wet[1] += int((ok & (lc == WATER)).sum())
            wet[2] += int((ok & (lc != WATER) & (ev > 0.5)).sum())
            wet[3] += int((ok & (lc != WATER)).sum())
        rows[label] = (acc_dtm, acc_h, total / n, ground_s / n, out, wet)
    print(f"DTM RMSE (m) on cells with <= {MAX_RELIEF_M:g} m true relief in 3x3; world seed {args.seed}, "
          f"{args.scenes} scenes ({raw})")
    print(f"{'clouds':<14}{'raster':<22}{'open':>8}{'forest':>8}{'cells open/forest':>20}")
    for label, (acc_dtm, acc_h, *_rest) in rows.items():  # noqa: B007 - unpacking documents the row
        cells = f"{acc_dtm['open'][1]}/{acc_dtm['forest'][1]}"
        print(f"{label:<14}{'dtm (ground model)':<22}{_rmse(acc_dtm, 'open'):>8}{_rmse(acc_dtm, 'forest'):>8}"
              f"{cells:>20}")
        print(f"{label:<14}{'height (mean z)':<22}{_rmse(acc_h, 'open'):>8}{_rmse(acc_h, 'forest'):>8}")
    print("targets: classified <= 0.15 open / <= 0.5 forest; filter (unclassified) <= 0.3 / <= 1.0")
    print("\nwater_evidence: mean on true water cells, share of land cells > 0.5")
    for label, row in rows.items():
        w = row[5]
        print(f"{label:<14}{w[0] / max(w[1], 1):8.3f} ({w[1]} cells){w[2] / max(w[3], 1):10.4f}")
    print("\nprepare time per scene (one worker, wall s)")
    print(f"{'clouds':<14}{'with ground':>12}{'ground step':>12}{'share':>8}{'without':>10}{'ratio':>8}")
    for label, (_a, _h, per, gs, *_rest) in rows.items():
        print(f"{label:<14}{per:12.2f}{gs:12.2f}{100 * gs / per:7.1f}%{per - gs:10.2f}{per / (per - gs):8.2f}")
    print("target: with / without <= 1.5")
    cand = candidates(raw_u, rows["unclassified"][4], raw_u, not args.no_csf)
    print("\nground filter candidates on the unclassified clouds (same per-cell DTM)")
    print(f"{'filter':<10}{'open':>8}{'forest':>8}{'s/scene':>9}")
    for name, acc in cand.items():
        print(f"{name:<10}{_rmse(acc, 'open'):>8}{_rmse(acc, 'forest'):>8}{acc['time'] / acc['n']:9.2f}")
    if "csf" not in cand and not args.no_csf:
        print("csf: not installed (pip install cloth-simulation-filter)")


if __name__ == "__main__":
    main()
