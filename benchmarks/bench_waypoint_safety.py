"""Waypoint segments that cross lethal or unknown cells: plain resampling (before) vs the line-of-sight repair (after).

On prepared synthetic scenes (``lightning-trav synth`` + ``prepare``; ``--make N`` runs both for
the demo's world, seed 0, 300 m scenes), every goal-directed trajectory of a scene (the
benchmark's queries) is planned start -> goal with the robot's planner (``deploy.replanner``,
K routes, 5 m endpoint snap) on each costmap below, and each route is written as waypoints
every ``--spacing`` m two ways: ``before``, the plain chord resampling
(``route_waypoints(..., cost=None)``), and ``after``, what the robot now writes (grid-path
vertices added where a segment would touch a blocked cell). Per costmap and split:

* ``cross``: segments whose interior enters a blocked cell (dense sampling, 0.01 cell steps,
  1e-6 cell margin): the robot would drive through it;
* ``touch``: segments whose closed supercover (``planning.line_of_sight.segment_cells``: edges and
  corners included) holds a blocked cell, except segments on one move of the grid path (the
  planner's own diagonal past a lethal corner grazes it too);
* ``routes``: routes with at least one ``cross`` segment; ``wp``: waypoints per route;
* ``ms``: waypoint time per route (the reference, ``before``, measured in the same run).

Costmaps: ``uniform`` and ``height`` baselines under the default hard constraints (their lethal
cells are OSM water, as on the robot), ``truth`` (the world's hidden cost, the benchmark's
oracle: unconstrained). The learned model is left out (it needs a trained checkpoint); its
lethal cells are the same constraint masks.

Measured (2026-12-20, the demo world: synth seed 0, 6 scenes, all 444 trajectories' goal-directed
queries, K = 4, 10 m): routes with a crossing segment before/after: height 445/0 of 542, uniform
422/0 of 547, truth 23/0 of 178 (held-out test scene: 36/0 of 51, 43/0 of 55, 2/0 of 19);
crossing segments 1860/0, 1235/0, 24/0; waypoints per route 32.6 -> 40.9 (height); ~3 ms per
route either way. The grid paths themselves touch no blocked cell.

    python benchmarks/bench_waypoint_safety.py --scenes DIR/scenes [--spacing 10] [--k 4]
    python benchmarks/bench_waypoint_safety.py --make 6 --work /tmp/wp_world   # synth + prepare first
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from lightning_trav_deploy.replanner import Replanner
from lightning_trav_deploy.waypoints import Waypoints, route_waypoints

from lightning_trav import InputError
from lightning_trav.benchmark.baselines import height_costmap, uniform_costmap
from lightning_trav.benchmark.external import load_external_costmap
from lightning_trav.benchmark.runner import Method, RunConfig, planner_cost, queries
from lightning_trav.data.scene import load_scene
from lightning_trav.data.training.splits import scene_split
from lightning_trav.geo.crs import transformer
from lightning_trav.planning.line_of_sight import blocked_cells, segment_cells
from lightning_trav.runtime.constraints import Constraints


def make_world(work: Path, n: int) -> Path:
    """``synth`` (seed 0, the demo's world) and ``prepare`` into ``work``; the scenes root."""
    py = [sys.executable, "-m", "lightning_trav"]
    if not (work / "raw").is_dir():
        subprocess.run([*py, "synth", "--out", str(work / "raw"), "--scenes", str(n), "--seed", "0", "--quiet"],
                       check=True)
    if not (work / "scenes" / "index.json").is_file():
        subprocess.run([*py, "prepare", "--raw", str(work / "raw"), "--out", str(work / "scenes")], check=True)
    return work / "scenes"


def rowcol(wp: Waypoints, grid) -> np.ndarray:
    """(N, 2) continuous (row, col) of the waypoints on the scene grid."""
    x, y = transformer(wp.utm_crs, grid.crs).transform(wp.easting, wp.northing)
    r, c = grid.world_to_pixel(np.asarray(x), np.asarray(y))
    return np.stack([np.asarray(r), np.asarray(c)], axis=1)


def on_one_move(a: np.ndarray, b: np.ndarray, tol: float = 1e-6) -> bool:
    """Both ends on the move between the centres of two neighbouring cells (the grid path's own step)."""
    r0, c0 = np.floor(0.5 * (a + b) - 0.5).astype(int)
    centres = [np.array([r0 + i + 0.5, c0 + j + 0.5]) for i in (0, 1) for j in (0, 1)]
    for k, p in enumerate(centres):
        for q in centres[k + 1:]:
            d = q - p
            if max(np.hypot(*(p + np.clip(np.dot(x - p, d) / np.dot(d, d), 0, 1) * d - x)) for x in (a, b)) <= tol:
                return True
    return False


def bad_segments(pts: np.ndarray, blocked: np.ndarray) -> tuple[int, int]:
    """(crossing, touching) segment counts of a waypoint polyline in (row, col)."""
    h, w = blocked.shape
    cross = touch = 0
    for a, b in zip(pts[:-1], pts[1:]):
        n = max(2, int(np.ceil(np.hypot(*(b - a)) / 0.01)) + 1)
        s = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
        f = np.floor(s)
        frac = s - f
        inside = np.all((frac > 1e-6) & (frac < 1 - 1e-6), axis=1)
        r, c = np.clip(f[:, 0].astype(int), 0, h - 1), np.clip(f[:, 1].astype(int), 0, w - 1)
        cross += bool((inside & blocked[r, c]).any())
        cc = segment_cells(a, b)
        hit = blocked[np.clip(cc[:, 0], 0, h - 1), np.clip(cc[:, 1], 0, w - 1)].any()
        touch += bool(hit) and not on_one_move(a, b)
    return cross, touch


def methods(world: Path) -> list[Method]:
    """The costmaps to plan on (see the module docstring)."""
    truth = world.parent / "raw" / "truth"
    out = [Method("uniform", "sanity", uniform_costmap), Method("height", "baseline", height_costmap)]
    if truth.is_dir():
        out.append(Method("truth", "oracle",
                          lambda s: load_external_costmap(truth / f"{s.scene_id}_cost.tif", s.grid)))
    return out


def main(argv: list[str] | None = None) -> int:
    """Print crossings before / after per costmap and split."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=Path, help="prepared scenes root (index.json)")
    ap.add_argument("--make", type=int, default=0, help="synth + prepare this many scenes into --work first")
    ap.add_argument("--work", type=Path, default=Path("/tmp/wp_world"))
    ap.add_argument("--spacing", type=float, default=10.0, help="waypoint spacing (m), the CLIs' default")
    ap.add_argument("--k", type=int, default=4)
    ap.add_argument("--max-queries", type=int, default=20, help="trajectories per scene (the first ones; 0: all)")
    args = ap.parse_args(argv)
    root = args.scenes or make_world(args.work, args.make or 6)
    test = {Path(p).name for p in scene_split(root, "test")}
    config, constraints = RunConfig(), Constraints()
    acc: dict[tuple[str, str], np.ndarray] = {}
    for path in scene_split(root, "all"):
        scene = load_scene(path)
        splits = ("held-out (test)", "all scenes") if Path(path).name in test else ("all scenes",)
        for m in methods(Path(root)):
            cost = planner_cost(m, scene, constraints)
            blocked = blocked_cells(cost)
            rp = Replanner(cost, scene.grid, k=args.k, spacing_m=args.spacing)
            qs = queries(scene, config)
            for q in qs[: args.max_queries] if args.max_queries else qs:
                cells = [np.clip(scene.grid.world_to_cell(*q["xy"][i]), 0, np.array(scene.grid.shape) - 1)
                         for i in (0, -1)]
                rp.set_pose_cell(tuple(int(v) for v in cells[0]))
                rp.set_goal_cell(tuple(int(v) for v in cells[1]))
                try:
                    routes = rp.plan()
                except InputError as exc:  # unreachable, or an endpoint too far off passable ground: no query
                    print(f"  {scene.scene_id} {m.name}: skipped ({str(exc)[:80]})", file=sys.stderr)
                    continue
                for r in routes:
                    t0 = time.perf_counter()
                    plain = route_waypoints(r.cells, scene.grid, args.spacing, rp.utm_crs, cost=None)
                    t1 = time.perf_counter()
                    fixed = route_waypoints(r.cells, scene.grid, args.spacing, rp.utm_crs, cost=rp.cost)
                    t2 = time.perf_counter()
                    cb, tb = bad_segments(rowcol(plain, scene.grid), blocked)
                    ca, ta = bad_segments(rowcol(fixed, scene.grid), blocked)
                    row = np.array([1, cb > 0, ca > 0, cb, ca, tb, ta, len(plain), len(fixed), t1 - t0, t2 - t1,
                                    len(plain) - 1, len(fixed) - 1])
                    for sp in splits:
                        acc[(sp, m.name)] = acc.get((sp, m.name), 0) + row
    print(f"waypoints every {args.spacing:g} m, K = {args.k}; before = plain resampling, after = line-of-sight repair")
    print(f"{'split':<16} {'costmap':<8} {'routes':>6} {'routes x':>13} {'cross seg':>13} {'touch seg':>13} "
          f"{'wp/route':>13} {'ms/route':>13}")
    print(f"{'':<16} {'':<8} {'':>6} {'before/after':>13} {'before/after':>13} {'before/after':>13} "
          f"{'before/after':>13} {'before/after':>13}")
    for (sp, name), a in sorted(acc.items()):
        n = a[0]
        print(f"{sp:<16} {name:<8} {int(n):>6} {int(a[1]):>6}/{int(a[2]):<6} {int(a[3]):>6}/{int(a[4]):<6} "
              f"{int(a[5]):>6}/{int(a[6]):<6} {a[7] / n:>6.1f}/{a[8] / n:<6.1f} "
              f"{1e3 * a[9] / n:>6.2f}/{1e3 * a[10] / n:<6.2f}")
    for (sp, name), a in sorted(acc.items()):
        print(f"{sp} {name}: segments {int(a[11])} before, {int(a[12])} after")
    return 0


if __name__ == "__main__":
    sys.exit(main())
