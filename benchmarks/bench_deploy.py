"""Onboard performance side by side in one run, on this CPU, against the targets of issue 5.

1. Network latency, one tile: onnxruntime (exported graph, deploy's SessionOptions) vs torch
   eager, at 512 x 512 and 1024 x 1024 LiDAR cells (imagery x image_scale), best of --repeat.
2. Replanning on a 1024 x 1024 costmap, K = 4 distinct routes: pose + goal, then obstacles
   injected on the current route, each replan timed (target < 1 s for 1 Hz replanning).
3. Tiled inference (onnxruntime) over a --area x --area operating area (default 4096): wall
   time, tiles, peak RSS (sampled every 5 ms) above the inputs held in memory.

    .venv/bin/python benchmarks/bench_deploy.py [--repeat 3] [--area 4096] [--tile 512] [--ckpt CKPT]

Without --ckpt the network is the default config's (small CNN, image_scale 2), randomly
initialised: latency does not depend on the weights.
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


def bench_tiled(onnx_path: Path, area: int, tile: int) -> None:
    from lightning_trav.inference import tile_starts, tiled_predict
    from lightning_trav.runtime.session import ModelSession

    sess = ModelSession(onnx_path)
    m = sess.meta
    s = m.image_scale
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (3, area * s, area * s), dtype=np.uint8)  # uint8: scaled per tile
    lidar = rng.random((8, area, area), dtype=np.float32)
    overlap = tile // 8
    n_tiles = len(tile_starts(area, tile, overlap)) ** 2
    inputs_mb = (rgb.nbytes + lidar.nbytes) / 2**20
    print(
        f"\n[3] tiled inference (fresh process, torch not imported: {'torch' not in sys.modules}), onnxruntime, "
        f"{area}x{area} cells ({area * s}x{area * s} px imagery), tile {tile}, "
        f"overlap {overlap}: {n_tiles} tiles"
    )
    with PeakRSS() as mem:
        t = time.perf_counter()
        out = tiled_predict(sess.traversability, rgb, lidar, s, tile=tile, overlap=overlap, fixed_tile=m.fixed_tile,
                            multiple=m.multiple, progress=True)
        dt = time.perf_counter() - t
    work = (mem.peak - mem.base) / 2**20
    whole = 2 * area * area * 4 / 2**20
    print(f"{'wall time':>34} {dt:>10.1f} s   ({dt / n_tiles:.2f} s/tile, {area * area / dt / 1e6:.2f} Mcells/s)")
    print(f"{'inputs held (uint8 RGB + f32 stack)':>34} {inputs_mb:>10.0f} MiB")
    print(f"{'peak RSS above inputs':>34} {work:>10.0f} MiB   (output sum + weight maps {whole:.0f} MiB + one tile's "
          f"activations; a whole-area pass would need the activations of {area}x{area})")
    print(f"{'peak RSS total':>34} {mem.peak / 2**20:>10.0f} MiB   output finite: {bool(np.isfinite(out).all())}",
          flush=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--area", type=int, default=4096)
    ap.add_argument("--tile", type=int, default=512)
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
        torch.manual_seed(0)
        net, hp = build_network(image_encoder="small_cnn", image_scale=2, fusion_stride=4).eval(), {}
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
            # A fresh interpreter without torch, as on the robot: its RSS is deploy's alone.
            ctx = multiprocessing.get_context("spawn")
            proc = ctx.Process(target=bench_tiled, args=(onnx_path, args.area, args.tile))
            proc.start()
            proc.join()
            if proc.exitcode != 0:
                print(f"tiled inference stage failed (exit {proc.exitcode})")
                return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
