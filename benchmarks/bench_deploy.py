"""Onboard performance side by side in one run, on this CPU, against the targets of issue 5.

1. Network latency, one tile: onnxruntime (exported graph, deploy's SessionOptions) vs torch
   eager, at 512 x 512 and 1024 x 1024 LiDAR cells (imagery x image_scale), best of --repeat.
2. Replanning on a 1024 x 1024 costmap, K = 4 distinct routes: pose + goal, then obstacles
   injected on the current route, each replan timed (target < 1 s for 1 Hz replanning).
3. Tiled inference over a --area x --area operating area (default 4096), each run in a fresh
   process without torch, as on the robot: wall and CPU time, tiles, cells computed, peak RSS
   (sampled every 5 ms), and the CPU the rest of the machine used meanwhile (others' cores):
   - previous: the deploy path before 2026-12-20: the whole graph (path_logits too), full
     --tile tiles (the last one pushed back over its neighbour), overlap --tile // 8;
   - fp32: deploy now: the traversability-only graph, balanced --new-tile tiles, deploy's overlap;
   - int8: the same with the ``export --int8`` variant (static QDQ, u8 x s8);
   - torch: eager torch, the whole network, on --torch-tiles tiles of the fp32 run's tiling,
     extrapolated to its tile count (a whole 4096^2 torch run takes many minutes on 2 cores).
   Beside them, max / mean |T difference| over the area: fp32 vs previous (the tiling changed
   the seams only), int8 vs fp32 (the quantisation). Stage 3 at 4096: ~21 min at load average 20
   on 2 cores (161 + 99 + 34 CPU s, torch 2 tiles); docs/inference_speed.md holds the 2026-12-20 table.

    .venv/bin/python benchmarks/bench_deploy.py [--repeat 3] [--area 4096] [--tile 512] [--new-tile 768]
        [--ckpt CKPT] [--skip latency replan tiled]

Without --ckpt the network is configs/default.yaml's (U-Net decoder, small CNN at image_scale
2), randomly initialised: latency does not depend on the weights, the int8 error does (give the
checkpoint of a fit for it).
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Self

import numpy as np
import psutil
from rasterio.crs import CRS
from scipy.ndimage import gaussian_filter

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

REPLAN_TARGET_S = 1.0


class PeakRSS:
    """Peak resident memory of this process while the block runs (sampling thread)."""

    def __init__(self, every: float = 0.005) -> None:
        self.proc, self.every, self.peak, self._stop = psutil.Process(), every, 0, threading.Event()

    def __enter__(self) -> Self:
        self.base = self.proc.memory_info().rss
        self.peak = self.base
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()
        return self

    def _run(self) -> None:
        while not self._stop.is_set():
            self.peak = max(self.peak, self.proc.memory_info().rss)
            time.sleep(self.every)

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._t.join()
        self.peak = max(self.peak, self.proc.memory_info().rss)


def best_of(fn, repeat: int) -> float:
    """Best wall time of ``repeat`` calls after one warm-up."""
    fn()
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def bench_latency(net, onnx_path: Path, repeat: int) -> None:
    import torch
    from lightning_trav_export.onnx_export import example_inputs

    from lightning_trav.runtime.session import ModelSession

    sess = ModelSession(onnx_path)
    s = int(net.image_scale)
    print(f"\n[1] one-tile latency, torch {torch.__version__} ({torch.get_num_threads()} threads) vs onnxruntime "
          f"({sess.session.get_session_options().intra_op_num_threads} intra-op threads), best of {repeat}")
    print(
        f"{'tile (cells)':>14} {'imagery px':>12} {'torch eager s':>14} {'onnxruntime s':>14} "
        f"{'speed-up':>9} {'max|diff|':>10}"
    )
    for n in (512, 1024):
        image, lidar, start, goal = example_inputs(n, n, s)
        with torch.no_grad():
            t_torch = best_of(lambda x=(image, lidar, start, goal): net(*x), repeat)
            ref = net(image, lidar, start, goal)["traversability"].numpy()
        feeds = [x.numpy() for x in (image, lidar, start, goal)]
        t_ort = best_of(lambda f=feeds: sess.run(*f), repeat)
        diff = np.abs(sess.run(*feeds)["traversability"] - ref).max()
        print(
            f"{n:>9}x{n:<4} {n * s:>7}x{n * s:<4} {t_torch:>14.3f} {t_ort:>14.3f} "
            f"{t_torch / t_ort:>8.2f}x {diff:>10.1e}"
        )


def terrain(n: int, seed: int = 0) -> np.ndarray:
    """Off-road-like costmap in [0, 1]: multi-scale smooth noise, a cheap track, lethal blobs."""
    rng = np.random.default_rng(seed)
    c = sum(gaussian_filter(rng.random((n, n)), sig) * w for sig, w in ((n / 32, 1.0), (n / 128, 0.5), (2, 0.15)))
    c = (c - c.min()) / (c.max() - c.min())
    c = (0.15 + 0.75 * c**1.5).astype(np.float32)
    rows = (n / 2 + n / 5 * np.sin(np.linspace(0, 3, n))).astype(int)
    for d in range(-2, 3):
        c[np.clip(rows + d, 0, n - 1), np.arange(n)] = 0.03
    c[gaussian_filter(rng.random((n, n)), n / 64) > 0.515] = 1.0
    return c


def bench_replan(n: int = 1024, k: int = 4, n_obstacles: int = 4) -> None:
    """Replan timings: a corner-to-corner route (the longest search) with obstacles on it.

    Obstacles are dropped on the current best route and it is replanned from the same pose
    each time; K = 4 distinct and, for reference, K = 1 (one A*).
    """
    from lightning_trav_deploy.replan import Replanner

    from lightning_trav.geo.grid import SceneGrid
    from lightning_trav.planning import snap_to_traversable

    cost = terrain(n)
    grid = SceneGrid(CRS.from_epsg(26910), 500_000.0, 4_900_000.0, 1.0, n, n)
    start = snap_to_traversable(cost, (n - 20, 20), 50)
    goal = snap_to_traversable(cost, (20, n - 20), 50)
    small = SceneGrid(grid.crs, grid.x0, grid.y0, 1.0, 128, 128)
    warm = Replanner(cost[:128, :128], small, k=k)
    warm.set_pose_cell(snap_to_traversable(cost[:128, :128], (100, 10), 30))
    warm.set_goal_cell(snap_to_traversable(cost[:128, :128], (10, 100), 30))
    warm.plan()  # numba compilation, not a replanning cost
    print(f"\n[2] replanning, {n}x{n} costmap (1 m cells), pose and goal in opposite corners, "
          f"obstacle r = 8 m on the current best route each step (target < {REPLAN_TARGET_S:.0f} s)")
    print("   wall s on this shared machine; cpu s = the process's CPU time (the planner is single-threaded,")
    print("   so cpu s is what the wall time would be on one unshared core)")
    print(f"{'step':>22} {'K=' + str(k) + ' wall s':>11} {'cpu s':>7} {'routes':>7} {'best m':>8} {'K=1 wall s':>11} "
          f"{'cpu s':>7} {'target':>8}")
    rp = {kk: Replanner(cost, grid, k=kk) for kk in (k, 1)}
    for r in rp.values():
        r.set_pose_cell(start)
        r.set_goal_cell(goal)
    times, cpus, routes = [], [], []
    for i in range(n_obstacles + 1):
        if i:
            cells = routes[0].cells
            rr, cc = cells[len(cells) * i // (n_obstacles + 1)]
            x, y = grid.cell_to_world(rr, cc)
            for r in rp.values():
                r.add_obstacle(float(x), float(y), radius=8.0)
        t, c = time.perf_counter(), time.process_time()
        routes = rp[k].plan()
        dt, dc = time.perf_counter() - t, time.process_time() - c
        t, c = time.perf_counter(), time.process_time()
        one = rp[1].plan()
        d1, c1 = time.perf_counter() - t, time.process_time() - c
        times.append(dt)
        cpus.append(dc)
        label = "initial plan" if i == 0 else f"obstacle {i} + replan"
        verdict = "ok" if dt < REPLAN_TARGET_S else ("cpu ok" if dc < REPLAN_TARGET_S else "MISSED")
        print(f"{label:>22} {dt:>11.3f} {dc:>7.3f} {len(routes):>7} {routes[0].length_m:>8.1f} {d1:>11.3f} "
              f"{c1:>7.3f} {verdict:>8}")
        assert np.isclose(one[0].cost, routes[0].cost)  # the best of K is the A* optimum
    print(f"{'median / max K=' + str(k):>22} wall {np.median(times):.3f} / {max(times):.3f} s, "
          f"cpu {np.median(cpus):.3f} / {max(cpus):.3f} s   target {REPLAN_TARGET_S:.1f} s")


def machine_busy_cores() -> float:
    """Busy CPU seconds of the whole machine so far (every process), from /proc/stat."""
    t = psutil.cpu_times()
    return t.user + t.nice + t.system + t.irq + t.softirq + getattr(t, "steal", 0.0)


def tiled_inputs(area: int, s: int, channels: int) -> tuple[np.ndarray, np.ndarray]:
    """The synthetic operating area: uint8 RGB (scaled per tile) and a float32 LiDAR stack."""
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (3, area * s, area * s), dtype=np.uint8)
    lidar = rng.random((channels, area, area), dtype=np.float32)
    return rgb, lidar


def bench_tiled(onnx_path: Path, area: int, tile: int, overlap: int, outputs: tuple[str, ...] | None,
                full_tiles: bool, out_path: Path, queue) -> None:
    """One tiled run over the area in this (fresh, torch-free) process; figures go to ``queue``.

    ``full_tiles`` runs every tile at exactly ``tile`` cells, the last one pushed back: the
    dynamic-model tiling before balanced tiles (the fixed-tile rule is the same code).
    """
    from lightning_trav.inference import tiled_predict
    from lightning_trav.runtime.session import ModelSession

    sess = ModelSession(onnx_path, outputs=outputs)
    m = sess.meta
    rgb, lidar = tiled_inputs(area, m.image_scale, len(m.lidar_channels))
    shapes = []

    def run(image: np.ndarray, lid: np.ndarray) -> np.ndarray:
        shapes.append(lid.shape[2:])
        return sess.traversability(image, lid)

    busy0 = machine_busy_cores()
    with PeakRSS() as mem:
        t, c = time.perf_counter(), time.process_time()
        out = tiled_predict(run, rgb, lidar, m.image_scale, tile=tile, overlap=overlap, fixed_tile=full_tiles,
                            multiple=m.multiple)
        dt, dc = time.perf_counter() - t, time.process_time() - c
    others = max(0.0, (machine_busy_cores() - busy0 - dc) / dt)
    np.save(out_path, out)
    queue.put({"wall": dt, "cpu": dc, "tiles": len(shapes), "tile": f"{shapes[0][0]}x{shapes[0][1]}",
               "cells": int(sum(h * w for h, w in shapes)), "peak": mem.peak / 2**20,
               "work": (mem.peak - mem.base) / 2**20, "others": others, "torch": "torch" in sys.modules,
               "finite": bool(np.isfinite(out).all())})


def run_fresh(target, *args) -> dict:
    """``target(*args, queue)`` in a spawned interpreter (no torch, its own RSS); its figures."""
    ctx = multiprocessing.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=target, args=(*args, queue))
    proc.start()
    res = queue.get()
    proc.join()
    if proc.exitcode != 0:
        raise RuntimeError(f"tiled inference stage failed (exit {proc.exitcode})")
    return res


def torch_tiles(net, n_tiles: int, tile: int, s: int, channels: int, count: int) -> dict:
    """Eager torch over ``count`` tiles of ``tile`` cells, extrapolated to ``n_tiles``."""
    import torch

    rgb, lidar = tiled_inputs(tile, s, channels)
    image = torch.from_numpy(rgb[None].astype(np.float32) / 255.0)
    lid = torch.from_numpy(lidar[None])
    with torch.inference_mode():
        net(image, lid)  # warm-up
        t, c = time.perf_counter(), time.process_time()
        for _ in range(count):
            net(image, lid)
        dt, dc = (time.perf_counter() - t) / count, (time.process_time() - c) / count
    return {"wall": dt * n_tiles, "cpu": dc * n_tiles, "tiles": n_tiles, "tile": f"{tile}x{tile}",
            "cells": n_tiles * tile * tile, "measured": count}


def bench_area(net, onnx_path: Path, args) -> None:
    """Stage 3: the previous deploy path, deploy now (fp32, int8) and torch over one area, side by side."""
    from lightning_trav_export.onnx_export import size_multiple
    from lightning_trav_export.onnx_validate import reduced_precision_model

    from lightning_trav.inference import balanced_tile, tile_starts
    from lightning_trav.runtime.session import MAP_OUTPUTS
    from lightning_trav.runtime.tiling import tile_and_overlap

    area, s = args.area, int(net.image_scale)
    int8_path = onnx_path.with_name("model.int8.onnx")
    reduced_precision_model(onnx_path, int8_path, "int8", s)
    new_tile, new_ov = tile_and_overlap(args.new_tile, False)
    t_bal = balanced_tile(area, new_tile, new_ov, size_multiple(net))
    n_new = len(tile_starts(area, t_bal, new_ov)) ** 2
    print(f"\n[3] tiled inference over {area}x{area} cells ({area * s}x{area * s} px imagery), 2 cores shared "
          f"(load average {os.getloadavg()[0]:.1f}); each onnxruntime run in a fresh process without torch")
    runs = {}
    work = onnx_path.parent
    plan = {
        "previous": (onnx_path, args.tile, args.tile // 8, None, True),
        "fp32": (onnx_path, new_tile, new_ov, MAP_OUTPUTS, False),
        "int8": (int8_path, new_tile, new_ov, MAP_OUTPUTS, False),
    }
    for name, (path, tile, ov, outputs, full) in plan.items():
        runs[name] = run_fresh(bench_tiled, path, area, tile, ov, outputs, full, work / f"{name}.npy")
        runs[name]["overlap"] = ov
        print(f"   {name} done: {runs[name]['wall']:.1f} s wall, {runs[name]['cpu']:.1f} s CPU", flush=True)
    runs["torch"] = torch_tiles(net, n_new, t_bal, s, len(net.lidar_channels), args.torch_tiles)
    runs["torch"]["overlap"] = new_ov
    label = {"previous": "onnxruntime, previous (whole graph, full tiles)",
             "fp32": "onnxruntime fp32, T only, balanced tiles", "int8": "onnxruntime int8, T only, balanced",
             "torch": f"torch eager (from {args.torch_tiles} tiles)"}
    print(f"{'path':>48} {'wall s':>7} {'CPU s':>7} {'tiles':>10} {'overlap':>7} {'Mcells':>7} "
          f"{'CPU us/cell':>11} {'peak MiB':>9} {'others':>7}")
    for name, r in runs.items():
        print(f"{label[name]:>48} {r['wall']:>7.1f} {r['cpu']:>7.1f} {str(r['tiles']) + ' ' + r['tile']:>10} "
              f"{r['overlap']:>7} {r['cells'] / 1e6:>7.1f} {r['cpu'] / r['cells'] * 1e6:>11.2f} "
              f"{r.get('peak', float('nan')):>9.0f} {r.get('others', float('nan')):>7.2f}")
    print("   others = cores the rest of the machine kept busy during the run (2 = none left for it); "
          "CPU s = this process's user + system time, all threads; peak = the run's whole RSS")
    prev, fp32, int8 = (np.load(work / f"{n}.npy") for n in ("previous", "fp32", "int8"))
    for what, a, b in (("fp32 vs previous (seams only)", fp32, prev), ("int8 vs fp32", int8, fp32)):
        d = np.abs(a - b)
        print(f"   |T difference| {what:>30}: max {d.max():.4f}, mean {d.mean():.2e}, p99.9 "
              f"{np.quantile(d, 0.999):.4f} (T range {np.ptp(b):.3f})")
    for name in ("fp32", "int8"):
        r = runs[name]
        print(f"   {name}: {runs['previous']['cpu'] / r['cpu']:.2f}x less CPU than previous, "
              f"{runs['torch']['cpu'] / r['cpu']:.2f}x less than torch; wall on 2 free cores ~ CPU s / 2 = "
              f"{r['cpu'] / 2:.1f} s (target 30 s)")
    assert all(runs[n]["finite"] and not runs[n]["torch"] for n in ("previous", "fp32", "int8"))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--area", type=int, default=4096)
    ap.add_argument("--tile", type=int, default=512, help="the previous run's tile (and the latency export's)")
    ap.add_argument("--new-tile", type=int, default=768, help="largest tile of the balanced runs")
    ap.add_argument("--torch-tiles", type=int, default=2, help="tiles torch runs to extrapolate from")
    ap.add_argument("--ckpt", default=None)
    ap.add_argument("--skip", nargs="*", default=[], choices=("latency", "replan", "tiled"))
    args = ap.parse_args(argv)
    print(f"bench_deploy on {os.cpu_count()} CPU cores ({psutil.cpu_count(logical=False)} physical), "
          f"load average {os.getloadavg()[0]:.1f}")
    if {"latency", "tiled"} <= set(args.skip):
        if "replan" not in args.skip:
            bench_replan()
        return 0
    import torch
    from lightning_trav_export.onnx_export import export_network

    from lightning_trav.models.network import build_network, network_from_checkpoint

    torch.set_num_threads(os.cpu_count() or 1)
    if args.ckpt:
        net, hp = network_from_checkpoint(args.ckpt)
    else:
        import yaml

        torch.manual_seed(0)
        cfg = yaml.safe_load((Path(__file__).resolve().parents[1] / "configs" / "default.yaml").read_text())
        net, hp = build_network(**cfg["model"]["init_args"]["network"]).eval(), {}
    with tempfile.TemporaryDirectory() as tmp:
        onnx_path = Path(tmp) / "model.onnx"
        t = time.perf_counter()
        export_network(net, onnx_path, hp, tile=args.tile, log=lambda *_: None)
        print(f"export (dynamo, opset 18) + checker + parity: {time.perf_counter() - t:.1f} s")
        if "latency" not in args.skip:
            bench_latency(net, onnx_path, args.repeat)
        if "replan" not in args.skip:
            bench_replan()
        if "tiled" not in args.skip:
            bench_area(net, onnx_path, args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
