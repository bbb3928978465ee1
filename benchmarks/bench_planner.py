"""Planner timings side by side with compiled references, in one run, on the same costmaps.

Rows: our A* and our Dijkstra field; scikit-image MCP_Geometric (compiled Dijkstra with the
same edge rule when given cost + length_weight); scipy.sparse.csgraph.dijkstra (C, plus its
graph build); networkx A* on a smaller grid; exact Yen K=4 on 256 x 256; distinct K=4 on the
full grid. Every reference's route cost is checked against ours. Timings: best of --repeat.
Memory: peak RSS rise over the stage (sampled every 2 ms; numba's allocations bypass
tracemalloc), with the search's own arrays stated beside.

Replanning (K = 4, distinct mode): per --replan-sizes, on the ROS 2 node's benchmark map, CPU
(every thread of the process) and wall time of a cold plan (a fresh session), a new goal in a
session that planned to another goal before (buffers kept, field new), a warm replan with the
pose moved 10 % along the best route (same goal: the PlanCache's field serves) and a warm
replan after a lethal obstacle on the best route, beside scipy's compiled whole-map Dijkstra
from the goal on the same map (whose cost the best route must equal) and the planner of commit
--ref-rev (imported from a temporary copy of its lightning_trav/planning, with its own
PlanCache primed alike) on the same inputs, with checks that both return the same routes and
costs (on a map whose alternatives are pooled, ours differ by design: both sets of route costs
are printed). Ratios: ours/scipy is our wall time over scipy's CPU time, ref/ours the
reference's wall time over ours.

    .venv/bin/python benchmarks/bench_planner.py [--size 1024] [--repeat 3] [--seeds 0 1]
    .venv/bin/python benchmarks/bench_planner.py --replan-only [--replan-sizes 1024 4096]
"""

from __future__ import annotations

import argparse
import importlib
import math
import pathlib
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np
import psutil
from scipy.ndimage import gaussian_filter, label

import lightning_trav.planning as planning
from lightning_trav.planning import (
    DEFAULT_LENGTH_WEIGHT,
    astar,
    dijkstra_field,
    distinct_alternatives,
    max_pairwise_overlap,
    snap_to_traversable,
    yen_k_shortest,
)

LW = DEFAULT_LENGTH_WEIGHT  # the planners' default, as the benchmark and the robot use it
REF_REV = "b0f448a"  # the planner of the last session (bucketed goal field, sharpened penalised searches)
REF_REV_USED = [REF_REV]


def terrain(n: int, seed: int) -> np.ndarray:
    """Random-ish off-road costmap in [0, 1]: multi-scale smooth noise, cheap tracks, lethal blobs."""
    rng = np.random.default_rng(seed)
    c = sum(gaussian_filter(rng.random((n, n)), s) * w for s, w in ((n / 32, 1.0), (n / 128, 0.5), (2, 0.15)))
    c = (c - c.min()) / (c.max() - c.min())
    c = 0.15 + 0.75 * c**1.5
    rr, cc = np.mgrid[0:n, 0:n]
    for _ in range(4):  # a few winding tracks of low cost
        a, b, ph = rng.uniform(0.2, 0.8) * n, rng.uniform(0.05, 0.15) * n, rng.uniform(0, 2 * np.pi)
        track = np.abs(rr - (a + b * np.sin(2 * np.pi * cc / n * rng.uniform(1, 3) + ph))) < max(1.5, n / 400)
        c[track if rng.random() < 0.5 else track.T] = 0.05
    blobs = gaussian_filter(rng.random((n, n)), n / 100)
    c[blobs > np.quantile(blobs, 0.93)] = 1.0  # lethal: ~7 % of the map
    c[:8, :8] = c[-8:, -8:] = 0.2
    # Corner to corner must be reachable: fill the free pockets cut off from the start corner.
    labels, _ = label(c < 1.0, structure=np.ones((3, 3)))
    c[labels != labels[3, 3]] = 1.0
    if labels[3, 3] != labels[n - 4, n - 4]:
        c[n // 2 - 2 : n // 2 + 2, :] = np.minimum(c[n // 2 - 2 : n // 2 + 2, :], 0.3)  # a cross of road
        c[:, n // 2 - 2 : n // 2 + 2] = np.minimum(c[:, n // 2 - 2 : n // 2 + 2], 0.3)
        c[: n // 2, :8] = c[n // 2 :, -8:] = 0.3
    return c.astype(np.float32)


class PeakRSS:
    """Context manager sampling this process's RSS; ``.rise_mb`` = peak minus start."""

    def __enter__(self):
        self.proc = psutil.Process()
        self.start = self.peak = self.proc.memory_info().rss
        self.stop = False
        self.thread = threading.Thread(target=self._poll, daemon=True)
        self.thread.start()
        return self

    def _poll(self):
        while not self.stop:
            self.peak = max(self.peak, self.proc.memory_info().rss)
            time.sleep(0.002)

    def __exit__(self, *exc):
        self.stop = True
        self.thread.join()
        self.peak = max(self.peak, self.proc.memory_info().rss)
        self.rise_mb = (self.peak - self.start) / 2**20


class Timing(float):
    """Best wall seconds (the float value) with the best CPU seconds of this thread as ``.cpu``.

    The CPU time is what the run costs when the shared 2-core machine is not oversubscribed;
    ratios between rows are taken on it.
    """

    cpu: float


def best_of(fn, repeat: int):
    """(Timing, last result, peak RSS rise MB over all repeats)."""
    walls, cpus = [], []
    with PeakRSS() as mem:
        for _ in range(repeat):
            t, tc = time.perf_counter(), time.thread_time()
            out = fn()
            cpus.append(time.thread_time() - tc)
            walls.append(time.perf_counter() - t)
    timing = Timing(min(walls))
    timing.cpu = min(cpus)
    return timing, out, mem.rise_mb


def grid_csr(c: np.ndarray):
    """Scipy CSR graph of the costmap with our edge weights (both directions)."""
    from scipy.sparse import csr_matrix

    n, m = c.shape
    w = np.where(c < 1.0, c.astype(np.float64), np.inf)
    idx = np.arange(n * m).reshape(n, m)
    rows, cols, vals = [], [], []
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
        a0 = idx[: n - dr, max(0, -dc) : m - max(0, dc)]
        b0 = idx[dr:, max(0, dc) : m + min(0, dc)]
        wa, wb = w.ravel()[a0.ravel()], w.ravel()[b0.ravel()]
        ok = np.isfinite(wa) & np.isfinite(wb)
        e = (0.5 * (wa + wb) + LW) * (math.sqrt(2.0) if dr and dc else 1.0)
        rows += [a0.ravel()[ok], b0.ravel()[ok]]
        cols += [b0.ravel()[ok], a0.ravel()[ok]]
        vals += [e[ok], e[ok]]
    return csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n * m, n * m))


def networkx_astar(c: np.ndarray, start, goal):
    """(graph build s, search s, cost) with networkx on the same weights."""
    import networkx as nx

    t = time.perf_counter()
    g = nx.Graph()
    n, m = c.shape
    for r in range(n):
        for q in range(m):
            if c[r, q] >= 1.0:
                continue
            for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
                r2, q2 = r + dr, q + dc
                if 0 <= r2 < n and 0 <= q2 < m and c[r2, q2] < 1.0:
                    st = math.sqrt(2.0) if dr and dc else 1.0
                    g.add_edge((r, q), (r2, q2), weight=(0.5 * (float(c[r, q]) + float(c[r2, q2])) + LW) * st)
    build = time.perf_counter() - t
    hs = float(c[c < 1.0].min()) + LW

    def h(a, b):
        ar, ac = abs(a[0] - b[0]), abs(a[1] - b[1])
        return (max(ar, ac) - min(ar, ac) + math.sqrt(2.0) * min(ar, ac)) * hs

    t = time.perf_counter()
    cost = nx.astar_path_length(g, start, goal, heuristic=h, weight="weight")
    return build, time.perf_counter() - t, cost


def row(name: str, seconds: float, cost: float | None, mem: float | None = None, note: str = "") -> None:
    """One table line: wall ms, CPU ms (when measured), route cost, RSS rise, note."""
    cs = f"{cost:12.4f}" if cost is not None else " " * 12
    ms = f"{mem:8.1f}" if mem is not None else " " * 8
    cpu = f"{seconds.cpu * 1e3:9.1f}" if isinstance(seconds, Timing) else " " * 9
    print(f"  {name:<44s} {seconds * 1e3:9.1f} {cpu}  {cs}  {ms}  {note}")


def bench_full_grid(c: np.ndarray, seed: int, repeat: int) -> None:
    """A*, Dijkstra, the two compiled references and distinct K=4 on one full-size costmap."""
    from scipy.sparse.csgraph import dijkstra as sp_dijkstra
    from skimage.graph import MCP_Geometric

    n = c.shape[0]
    s, t = (3, 3), (n - 4, n - 4)
    print(f"\n{n}x{n} terrain seed {seed} ({np.mean(c >= 1):.1%} lethal), start {s} goal {t}")
    ta, pa, ma = best_of(lambda: astar(c, s, t, length_weight=LW), repeat)
    row("ours: A* (numba, octile heuristic)", ta, pa.cost, ma, f"{len(pa)} cells")
    td, fd, md = best_of(lambda: dijkstra_field(c, s, length_weight=LW), repeat)
    row("ours: Dijkstra field (numba)", td, float(fd[t]), md, "whole grid")
    mcp_cost = np.where(c < 1.0, c.astype(np.float64) + LW, np.inf)

    def mcp():
        m = MCP_Geometric(mcp_cost)
        cum, _ = m.find_costs([s], [t])
        return float(cum[t])

    tm, cm, mm = best_of(mcp, repeat)
    row("skimage MCP_Geometric (compiled Dijkstra)", tm, cm, mm, f"A*/MCP = {ta.cpu / tm.cpu:.2f}x cpu")
    tb, graph, mb = best_of(lambda: grid_csr(c), 1)
    row("scipy csgraph: graph build", tb, None, mb)
    tsp, dsp, msp = best_of(lambda: sp_dijkstra(graph, indices=s[0] * n + s[1]), repeat)
    csp = float(dsp[t[0] * n + t[1]])
    row("scipy csgraph.dijkstra (C, search only)", tsp, csp, msp, f"A*/scipy = {ta.cpu / tsp.cpu:.2f}x cpu")
    for name, v in (("MCP", cm), ("scipy", csp)):
        assert abs(v - pa.cost) < 1e-6 * pa.cost, f"{name} cost {v} != ours {pa.cost}"
    tk, alts, mk = best_of(lambda: distinct_alternatives(c, s, t, 4, length_weight=LW), repeat)
    stretch = max(p.cost for p in alts) / alts[0].cost - 1
    overlap = max_pairwise_overlap([p.cells for p in alts], 8)
    row("ours: distinct K=4 (penalty re-planning)", tk, alts[0].cost, mk,
        f"{len(alts)} routes, max overlap(8) {overlap:.2f}, max stretch {stretch:.1%}")
    print(f"  search arrays of one {n}x{n} search: {n * n * (8 + 4 + 4 + 8 + 8 + 4) / 2**20:.0f} MB"
          f" (g, parent, heap slot, heap f/g/node); weights {n * n * 8 / 2**20:.0f} MB")


def reference_planning(rev: str):
    """The planning package of commit ``rev``, imported from a temporary copy as ``ref_planning``."""
    root = pathlib.Path(__file__).resolve().parents[1]
    tmp = pathlib.Path(tempfile.mkdtemp(prefix="ref_planning_"))
    tar = subprocess.run(["git", "-C", str(root), "archive", rev, "lightning_trav/planning"], check=True,
                         capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(tmp)], input=tar, check=True)
    pkg = tmp / "ref_planning"
    (tmp / "lightning_trav" / "planning").rename(pkg)
    for f in pkg.glob("*.py"):
        f.write_text(f.read_text().replace("lightning_trav.planning", "ref_planning"))
    sys.path.insert(0, str(tmp))
    return importlib.import_module("ref_planning")


def timed(fn, repeat: int, before=None):
    """(best CPU s of the process, best wall s, last result); ``before`` runs untimed ahead of each try.

    The process's CPU time counts every thread: on a map whose alternatives are pooled the
    planner searches them in a second thread beside the exact field, so the wall time is what
    the robot waits for and the CPU time what both cores spent (on a loaded machine the wall
    time shows the load on top).
    """
    cpu, wall, out = math.inf, math.inf, None
    for _ in range(repeat):
        if before is not None:
            before()
        t, tc = time.perf_counter(), time.process_time()
        out = fn()
        cpu = min(cpu, time.process_time() - tc)
        wall = min(wall, time.perf_counter() - t)
    return cpu, wall, out


def same_routes(a, b) -> bool:
    """Equal count, cells and (exactly) costs."""
    return len(a) == len(b) and all(np.array_equal(x.cells, y.cells) and x.cost == y.cost for x, y in zip(a, b))


def same_costs(a, b) -> bool:
    """Equal count and costs to 1e-9 relative (routes may differ only between exactly tied ones)."""
    return len(a) == len(b) and all(abs(x.cost - y.cost) <= 1e-9 * y.cost for x, y in zip(a, b))


COLD = "cold plan (fresh session)"


def plan_replans(planning, c, blocked, s, pose, t, t_before, repeat: int):
    """{case: (cpu, wall, routes)} of one planning package on a cold plan and the three replanning events.

    A new goal is timed in a session that planned towards ``t_before`` first (the robot's case:
    its buffers exist, the field is new), beside a cold plan in a fresh session.
    """
    cases = (
        (COLD, c, s, None),
        ("new goal (session planned before)", c, s, (c, s, t_before)),
        ("pose moved 10 % along the route", c, pose, (c, s, t)),
        ("lethal obstacle on the route", blocked, pose, (c, pose, t)),
    )
    out = {}
    for name, cost, start, prime in cases:
        cache = planning.PlanCache()

        def prep(cache=cache, prime=prime):
            cache.__init__()  # a fresh session, primed by the plan before the event
            if prime is not None:
                planning.distinct_alternatives(*prime, 4, length_weight=LW, cache=cache)

        out[name] = (cost, start, *timed(lambda cost=cost, start=start, cache=cache: planning.distinct_alternatives(
            cost, start, t, 4, length_weight=LW, cache=cache), repeat, prep))
    return out


def bench_replan(n: int, seed: int, repeat: int, ref) -> None:
    """New goal, pose moved, obstacle: ours beside scipy's compiled Dijkstra and the reference commit's planner.

    On the ROS 2 node's benchmark map (``bench_deploy.terrain``, pose and goal in opposite
    corners, as ``bench_ros2.py``), the obstacle a lethal disk of 8 cells on the best route.
    scipy: ``csgraph.dijkstra`` from the goal over the whole map with our edge weights (graph
    build not counted), the exact planner whose cost the best route must match.
    """
    from bench_deploy import terrain as deploy_terrain
    from scipy.sparse.csgraph import dijkstra as sp_dijkstra

    c = deploy_terrain(n, seed)
    s, t = snap_to_traversable(c, (n - 20, 20), 50), snap_to_traversable(c, (20, n - 20), 50)
    t_before = snap_to_traversable(c, (20, n - 60), 50)  # bench_ros2's other goal
    first = distinct_alternatives(c, s, t, 4, length_weight=LW)
    best = first[0].cells
    pose = tuple(int(x) for x in best[len(best) // 10])
    blocked = c.copy()
    mr, mc = best[len(best) // 2]
    rr, cc = np.mgrid[0:n, 0:n]
    blocked[np.hypot(rr - mr, cc - mc) <= 8 + 0.5 * math.sqrt(2.0)] = 1.0  # deploy.replan's disk rule
    rep = 1 if n > 2048 else repeat
    print(f"\nreplanning {n}x{n} terrain seed {seed}, K=4 distinct, start {s} goal {t}; best of {rep}, "
          f"load avg {psutil.getloadavg()[0]:.1f}")
    ours = plan_replans(planning, c, blocked, s, pose, t, t_before, rep)
    theirs = plan_replans(ref, c, blocked, s, pose, t, t_before, rep) if ref is not None else None
    scipy_of = {}
    for key, cost in (("free", c), ("blocked", blocked)):
        graph = grid_csr(cost)
        scipy_of[key] = timed(lambda graph=graph: sp_dijkstra(graph, indices=t[0] * n + t[1]), rep)
    ref_name = "ref " + (REF_REV_USED[0] if ref is not None else "-")
    print(f"  {'':<34s} {'ours cpu':>8s} {'wall':>6s} {ref_name + ' cpu':>13s} {'wall':>6s} {'scipy cpu':>9s}"
          f" {'wall':>6s} {'ours/scipy':>10s} {'ref/ours':>8s}  checks")
    for name, (cost, start, cpu, wall, routes) in ours.items():
        sc_cpu, sc_wall, dist = scipy_of["blocked" if cost is blocked else "free"]
        exact = float(dist[start[0] * n + start[1]])
        checks = [f"{len(routes)} routes", f"best = scipy: {abs(routes[0].cost - exact) <= 1e-9 * exact}"]
        if name != COLD:
            cold = distinct_alternatives(cost, start, t, 4, length_weight=LW)
            checks.append(f"cached = cold: {same_routes(routes, cold)}")
        ref_cpu = ref_wall = ratio = ""
        ref_costs = "-"
        if theirs is not None:
            rc, rw, rr_ = theirs[name][2], theirs[name][3], theirs[name][4]
            ref_cpu, ref_wall, ratio = f"{rc:13.3f}", f"{rw:6.2f}", f"{rw / wall:8.2f}"
            ref_costs = " / ".join(f"{r.cost:.1f}" for r in rr_)
            checks.append(f"= ref: routes {same_routes(routes, rr_)}, costs {same_costs(routes, rr_)}")
        print(f"  {name:<34s} {cpu:8.3f} {wall:6.2f} {ref_cpu:>13s} {ref_wall:>6s} {sc_cpu:9.3f} {sc_wall:6.2f}"
              f" {wall / sc_cpu:10.2f} {ratio:>8s}  {'; '.join(checks)}")
        costs = " / ".join(f"{r.cost:.1f}" for r in routes)
        print(f"  {'':<34s} route costs: ours {costs}; ref {ref_costs}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=1024)
    ap.add_argument("--yen-size", type=int, default=256)
    ap.add_argument("--nx-size", type=int, default=256, help="networkx grid size (0 skips)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--replan-sizes", type=int, nargs="*", default=[1024, 4096])
    ap.add_argument("--ref-rev", default=REF_REV, help="commit of the reference planner ('' skips it)")
    ap.add_argument("--replan-only", action="store_true", help="only the replanning section")
    args = ap.parse_args(argv)
    warm = terrain(64, 0)
    astar(warm, (0, 0), (63, 63))
    dijkstra_field(warm, (0, 0))
    yen_k_shortest(warm, (0, 0), (63, 63), 2)
    distinct_alternatives(warm, (0, 0), (63, 63), 2)  # numba compile / cache load off the clock
    ref = reference_planning(args.ref_rev) if args.ref_rev else None
    REF_REV_USED[0] = args.ref_rev
    if ref is not None:
        ref.distinct_alternatives(warm, (0, 0), (63, 63), 2)
    print(f"cpu: {psutil.cpu_count()} logical cores, load avg {psutil.getloadavg()[0]:.2f}")
    for n in args.replan_sizes:
        bench_replan(n, args.seeds[0], args.repeat, ref)
    if args.replan_only:
        return 0
    n = args.size
    print(f"cpu: {psutil.cpu_count()} logical cores, load avg {psutil.getloadavg()[0]:.2f}; best of {args.repeat}")
    print(f"  {'':<44s} {'wall ms':>9s} {'cpu ms':>9s}  {'route cost':>12s}  {'RSS +MB':>8s}")
    for seed in args.seeds:
        bench_full_grid(terrain(n, seed), seed, args.repeat)

    ny = args.yen_size
    c = terrain(ny, args.seeds[0])
    s, t = (3, 3), (ny - 4, ny - 4)
    print(f"\n{ny}x{ny} terrain seed {args.seeds[0]}")
    ty, ys, my = best_of(lambda: yen_k_shortest(c, s, t, 4, length_weight=LW), args.repeat)
    row("ours: exact Yen K=4 (A* spur searches)", ty, ys[-1].cost, my,
        f"costs {', '.join(f'{p.cost:.4f}' for p in ys)}; max overlap(8) "
        f"{max_pairwise_overlap([p.cells for p in ys], 8):.2f}")
    td, alts, md = best_of(lambda: distinct_alternatives(c, s, t, 4, length_weight=LW), args.repeat)
    row("ours: distinct K=4", td, alts[-1].cost, md,
        f"costs {', '.join(f'{p.cost:.4f}' for p in alts)}; max overlap(8) "
        f"{max_pairwise_overlap([p.cells for p in alts], 8):.2f}")
    if args.nx_size:
        nn = args.nx_size
        c = terrain(nn, args.seeds[0])
        s, t = (3, 3), (nn - 4, nn - 4)
        print(f"\n{nn}x{nn} terrain seed {args.seeds[0]} (networkx is pure Python)")
        build, search, cost = networkx_astar(c, s, t)
        row("networkx: graph build", build, None)
        row("networkx: A* (same octile heuristic)", search, cost)
        ta, pa, _ = best_of(lambda: astar(c, s, t, length_weight=LW), args.repeat)
        row("ours: A*", ta, pa.cost, None, f"networkx/ours = {search / ta:.0f}x (search, wall)")
        assert abs(cost - pa.cost) < 1e-9 * cost
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
