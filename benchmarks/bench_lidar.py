"""LiDAR benchmark: LAZ decoding and rasterisation throughput (points/s) and peak memory.

Prints, side by side in one run, ``lightning_trav.data.raw.lidar_raster.rasterize_points`` and the
issue's reference -- a straightforward numpy version (np.unique voxels + bincount sums +
batched eigh) -- on the same synthetic clouds (default 5 M and 20 M points at 20 pts/m^2, a
USGS-3DEP-like density: 20 M points is a 1 km^2 tile), plus LAZ decoding (lazrs, single-thread
and parallel, and the full ``read_lidar``) of a 5 M point file. Each measurement runs in a
fresh process so its peak RSS (sampled every 2 ms) is its own; threads are capped at
``--threads`` (default 2, the target's core count). The points come in random order, the worst
case for the per-cell gathers (real LAS files are in scan order, spatially coherent). Wall time
and CPU time are both printed: on a shared machine the wall time mostly measures the load.

    .venv/bin/python benchmarks/bench_lidar.py [--sizes 5e6,20e6] [--threads 2] [--decode 5e6]

Targets (issue 2, item 7): rasterisation >= 3 M points/s on 2 cores and < 3 GB peak for 20 M
points; reference measured 1.75 M points/s and 4.3 GB.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

DENSITY = 20.0  # points per m^2
G_RES = 0.9  # sqrt(15 / 20) = 0.87 m, rounded up to 3 x 0.3 m imagery pixels


def synthetic_cloud(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Terrain with slopes, ditches and a canopy layer; generated in chunks to keep the peak low."""
    side = float(np.sqrt(n / DENSITY))
    rng = np.random.default_rng(seed)
    x = np.empty(n)
    y = np.empty(n)
    z = np.empty(n)
    inten = np.empty(n, np.uint16)
    step = 2_000_000
    for a in range(0, n, step):
        b = min(n, a + step)
        m = b - a
        px = rng.uniform(0, side, m)
        py = rng.uniform(0, side, m)
        ground = 20 * np.sin(px / 150.0) + 0.05 * py + 1.5 * np.sin(px / 7.0) * np.cos(py / 11.0)
        ground -= 2.0 * (np.abs(((px + 0.3 * py) % 80.0) - 40.0) < 1.5)  # ditches
        canopy = (np.sin(px / 23.0) * np.sin(py / 29.0) > 0.4) & (rng.random(m) < 0.5)
        pz = ground + canopy * rng.uniform(2.0, 25.0, m) + rng.normal(0, 0.05, m)
        x[a:b] = 500_000.0 + px
        y[a:b] = 4_000_000.0 + py
        z[a:b] = 100.0 + pz
        inten[a:b] = np.clip(rng.normal(1800, 500, m) - 700 * canopy, 0, 65535).astype(np.uint16)
    return x, y, z, inten


def reference_numpy(x, y, z, intensity, grid, voxel):
    """The issue's reference: np.unique over int64 voxel keys, bincount sums, batched eigh."""
    H, W = grid.shape
    col = np.floor((x - grid.x0) / grid.res).astype(np.int64)
    row = np.floor((grid.y0 - y) / grid.res).astype(np.int64)
    cell = row * W + col
    count = np.bincount(cell, minlength=H * W)
    zsum = np.bincount(cell, weights=z, minlength=H * W)
    isum = np.bincount(cell, weights=intensity.astype(np.float64), minlength=H * W)
    vx = np.floor((x - grid.x0) / voxel).astype(np.int64)
    vy = np.floor((grid.y0 - y) / voxel).astype(np.int64)
    vz = np.floor((z - z.min()) / voxel).astype(np.int64)
    nvx, nvy = int(vx.max()) + 1, int(vy.max()) + 1
    key = (vz * nvy + vy) * nvx + vx
    _, inv, vcount = np.unique(key, return_inverse=True, return_counts=True)
    cx = np.bincount(inv, weights=x - grid.x0) / vcount
    cy = np.bincount(inv, weights=grid.y0 - y) / vcount
    cz = np.bincount(inv, weights=z) / vcount
    vcell = np.bincount(inv, weights=cell.astype(np.float64)) / vcount
    vcell = np.rint(vcell).astype(np.int64)
    nv = np.bincount(vcell, minlength=H * W).astype(np.float64)
    s = {}
    for name, a in (("x", cx), ("y", cy), ("z", cz)):
        s[name] = np.bincount(vcell, weights=a, minlength=H * W)
    for name, a, b in (("xx", cx, cx), ("xy", cx, cy), ("xz", cx, cz), ("yy", cy, cy), ("yz", cy, cz), ("zz", cz, cz)):
        s[name] = np.bincount(vcell, weights=a * b, minlength=H * W)
    ok = nv >= 3
    n = nv[ok]
    m = {k: s[k][ok] / n for k in ("x", "y", "z")}
    cov = np.empty((int(ok.sum()), 3, 3))
    idx = {"x": 0, "y": 1, "z": 2}
    for k in ("xx", "xy", "xz", "yy", "yz", "zz"):
        i, j = idx[k[0]], idx[k[1]]
        v = s[k][ok] / n - m[k[0]] * m[k[1]]
        cov[:, i, j] = v
        cov[:, j, i] = v
    _, vec = np.linalg.eigh(cov)
    slope = np.full(H * W, np.nan, np.float32)
    slope[ok] = np.arccos(np.abs(vec[:, 2, 0]))
    with np.errstate(invalid="ignore", divide="ignore"):
        height = (zsum / count).astype(np.float32)
        imean = isum / count
    lo, hi = np.percentile(intensity, [1, 99])
    inv_i = (1 - np.clip((imean - lo) / (hi - lo), 0, 1)).astype(np.float32)
    return {"height": height.reshape(H, W), "slope": slope.reshape(H, W), "inv_intensity": inv_i.reshape(H, W)}


class PeakRSS:
    """Peak resident memory of this process while the block runs (psutil, 2 ms sampling)."""

    def __enter__(self):
        import psutil

        self.proc = psutil.Process()
        self.base = self.proc.memory_info().rss
        self.peak = self.base
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()
        return self

    def _run(self):
        while not self._stop.is_set():
            self.peak = max(self.peak, self.proc.memory_info().rss)
            time.sleep(0.002)

    def __exit__(self, *exc):
        self._stop.set()
        self._t.join()
        self.peak = max(self.peak, self.proc.memory_info().rss)


def _grid(x, y):
    from rasterio.crs import CRS

    from lightning_trav.geo.grid import SceneGrid

    return SceneGrid.from_bounds(CRS.from_epsg(26910), x.min(), y.min(), x.max(), y.max(), G_RES)


def child(task: str, n: int, path: str | None) -> dict:
    """One measurement, in this (fresh) process."""
    import numba

    from lightning_trav.data.raw.lidar_raster import rasterize_points

    if task in ("ours", "reference"):
        x, y, z, inten = synthetic_cloud(n)
        grid = _grid(x, y)
        if task == "ours":  # compile (numba caches to disk; this loads it) and warm up on a small cloud
            rasterize_points(x[:10000], y[:10000], z[:10000], inten[:10000], grid)
        with PeakRSS() as mem:
            t0, c0 = time.perf_counter(), _cpu()
            if task == "ours":
                r = rasterize_points(x, y, z, inten, grid)
            else:
                r = reference_numpy(x, y, z, inten, grid, G_RES / 4)
            dt, cpu = time.perf_counter() - t0, _cpu() - c0
        inputs = x.nbytes + y.nbytes + z.nbytes + inten.nbytes
        slope = r["slope"]
        return {"task": task, "n": n, "seconds": dt, "pts_per_s": n / dt, "cpu_s": cpu, "peak_rss": mem.peak,
                "base_rss": mem.base, "inputs": inputs, "cells": int(np.prod(grid.shape)),
                "median_slope_deg": float(np.degrees(np.nanmedian(slope))), "threads": numba.get_num_threads()}
    import laspy

    from lightning_trav.data.raw.lidar import read_lidar

    with PeakRSS() as mem:
        t0, c0 = time.perf_counter(), _cpu()
        if task == "decode_lazrs":
            las = laspy.read(path, laz_backend=laspy.LazBackend.Lazrs)
            _ = las.x, las.y, las.z
        elif task == "decode_lazrs_parallel":
            las = laspy.read(path, laz_backend=laspy.LazBackend.LazrsParallel)
            _ = las.x, las.y, las.z
        else:
            read_lidar(path)
        dt, cpu = time.perf_counter() - t0, _cpu() - c0
    return {"task": task, "n": n, "seconds": dt, "pts_per_s": n / dt, "cpu_s": cpu, "peak_rss": mem.peak,
            "base_rss": mem.base}


def _cpu() -> float:
    """CPU seconds of this process, all threads (user + system)."""
    import resource

    ru = resource.getrusage(resource.RUSAGE_SELF)
    return ru.ru_utime + ru.ru_stime


def _spawn(task: str, n: int, threads: int, path: str | None = None) -> dict:
    env = dict(os.environ, NUMBA_NUM_THREADS=str(threads), OMP_NUM_THREADS=str(threads),
               OPENBLAS_NUM_THREADS=str(threads), MKL_NUM_THREADS=str(threads), RAYON_NUM_THREADS=str(threads))
    cmd = [sys.executable, __file__, "--child", task, "--n", str(n)] + (["--path", path] if path else [])
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    if out.returncode != 0:
        raise RuntimeError(f"{task} n={n} failed:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def write_laz(path: Path, n: int) -> None:
    """A LAS 1.4 point format 6 LAZ file of the synthetic cloud (lazrs)."""
    import laspy
    from pyproj import CRS

    x, y, z, inten = synthetic_cloud(n, seed=1)
    h = laspy.LasHeader(version="1.4", point_format=6)
    h.scales = np.array([0.01, 0.01, 0.01])
    h.offsets = np.array([500_000.0, 4_000_000.0, 0.0])
    h.add_crs(CRS.from_epsg(26910))
    las = laspy.LasData(h)
    las.x, las.y, las.z = x, y, z
    las.intensity = inten
    las.classification = np.full(n, 2, np.uint8)
    las.return_number = np.ones(n, np.uint8)
    las.number_of_returns = np.ones(n, np.uint8)
    las.write(path, do_compress=True, laz_backend=laspy.LazBackend.Lazrs)


def main(argv: list[str] | None = None) -> int:
    """Run every measurement in its own process and print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="5e6,20e6", help="cloud sizes to rasterise (points)")
    ap.add_argument("--decode", type=float, default=5e6, help="points in the LAZ decoding test (0: skip)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--no-reference", action="store_true", help="skip the numpy reference")
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--n", type=float, default=0, help=argparse.SUPPRESS)
    ap.add_argument("--path", default=None, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child:
        print(json.dumps(child(a.child, int(a.n), a.path)))
        return 0
    gb = 1024**3
    print(f"LiDAR benchmark: {a.threads} threads, {os.cpu_count()} CPUs visible, load average "
          f"{', '.join(f'{v:.1f}' for v in os.getloadavg())}; density {DENSITY} pts/m2, G_res {G_RES} m, "
          f"voxel {G_RES / 4} m")
    if a.decode > 0:
        n = int(a.decode)
        with tempfile.TemporaryDirectory() as d:
            p = Path(d) / "bench.laz"
            write_laz(p, n)
            print(f"\nLAZ decoding, {n / 1e6:.1f} M points ({p.stat().st_size / 1e6:.1f} MB):")
            for task in ("decode_lazrs", "decode_lazrs_parallel", "read_lidar"):
                r = _spawn(task, n, a.threads, str(p))
                print(f"  {task:24s} {r['seconds']:7.2f} s wall {r['pts_per_s'] / 1e6:6.2f} M points/s | "
                      f"{r['cpu_s']:6.2f} CPU-s {n / r['cpu_s'] / 1e6:6.2f} M points/CPU-s | "
                      f"peak RSS {r['peak_rss'] / gb:5.2f} GB")
    print("\nrasterisation after decoding (voxelise, mean height, normals, slope, intensity):")
    print(f"  {'points':>8s} {'impl':10s} {'wall s':>7s} {'M pts/s':>8s} {'CPU-s':>7s} {'M pts/CPU-s':>11s} "
          f"{'peak RSS':>9s} {'over inputs':>11s}  cells")
    for n in (int(float(s)) for s in a.sizes.split(",")):
        rows = [_spawn("ours", n, a.threads)]
        if not a.no_reference:
            rows.append(_spawn("reference", n, a.threads))
        for r in rows:
            name = "lightning" if r["task"] == "ours" else "numpy ref"
            print(f"  {n / 1e6:7.1f}M {name:10s} {r['seconds']:7.2f} {r['pts_per_s'] / 1e6:8.2f} {r['cpu_s']:7.2f} "
                  f"{n / r['cpu_s'] / 1e6:11.2f} {r['peak_rss'] / gb:7.2f} GB "
                  f"{(r['peak_rss'] - r['base_rss']) / gb:8.2f} GB  {r['cells']}  "
                  f"(median slope {r['median_slope_deg']:.2f} deg)")
        if len(rows) == 2:
            print(f"           speed-up x{rows[1]['seconds'] / rows[0]['seconds']:.2f} wall, "
                  f"x{rows[1]['cpu_s'] / rows[0]['cpu_s']:.2f} CPU")
    print("\ntargets: >= 3 M points/s on 2 cores, < 3 GB peak at 20 M points (reference: 1.75 M points/s, 4.3 GB).")
    print("On a shared machine wall time reflects the load; M points/CPU-s is what one dedicated core would do.")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    raise SystemExit(main())
