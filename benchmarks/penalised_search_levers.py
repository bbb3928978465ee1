"""Why the distinct mode's penalised searches expand a quarter of a 4096^2 map, and two levers that do not help.

On the ROS 2 node's benchmark map (``bench_deploy.terrain``, start and goal in opposite corners)
this runs the first penalised search of ``distinct_alternatives`` (the best route stamped with the
default penalty, strength 0.1, radius 16 cells; A* on the exact unpenalised cost-to-go field) and
prints its expansions, CPU time, penalised cost and the route's true cost beside:

- weighted A* (the heuristic times 1 + eps): bounded-suboptimal, the textbook way to expand less;
- no penalty within D cells of the start and the goal, where every route must share the kept one's
  cells (the stretches the lower bound of alternatives.py's docstring could not see).

Neither cuts the expansions by more than a quarter at 4096^2 (2026-12-20: 4.34 M exact, 3.24 M at
eps 0.2 with a 6 % dearer route; 1024^2 with free ends of 256 cells: 0.255 M -> 0.227 M), because
the penalised optimum pays its penalty along the middle, where it runs within the penalty band of
the kept route for long stretches: the excess over the unpenalised cost-to-go (~11 % of the route's
cost) is a property of the penalised problem, which no unpenalised bound sees.

    .venv/bin/python benchmarks/penalised_search_levers.py [--sizes 1024 4096]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_deploy import terrain  # noqa: E402

from lightning_trav.planning import DEFAULT_LENGTH_WEIGHT as LW  # noqa: E402
from lightning_trav.planning import snap_to_traversable  # noqa: E402
from lightning_trav.planning.alternatives import _stamp_penalty  # noqa: E402
from lightning_trav.planning.grid_search import H_FIELD, SearchSpace, _trace, cells_of, run_search  # noqa: E402
from lightning_trav.planning.path import path_cost, traversal_weights  # noqa: E402
from lightning_trav.planning.settings import DEFAULTS  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1024, 4096])
    ap.add_argument("--eps", type=float, nargs="+", default=[0.0, 0.02, 0.05, 0.1, 0.2])
    ap.add_argument("--free-ends", type=int, nargs="+", default=[32, 64, 128, 256])
    a = ap.parse_args(argv)
    radius, strength = 2.0 * DEFAULTS.buffer, DEFAULTS.penalty
    for n in a.sizes:
        c = terrain(n, 0)
        s, t = snap_to_traversable(c, (n - 20, 20), 50), snap_to_traversable(c, (20, n - 20), 50)
        w = traversal_weights(c, DEFAULTS.lethal)
        si, ti = s[0] * n + s[1], t[0] * n + t[1]
        to_goal, tree, _ = run_search(w, c.shape, ti, -1, length_weight=LW)
        best = cells_of(_trace(tree, ti, si)[::-1].copy(), n)
        bump = np.zeros(c.shape)
        _stamp_penalty(bump, best[:, 0], best[:, 1], radius)
        bump = bump.ravel()
        hmax = (1.0 + DEFAULTS.max_stretch) * to_goal[si]
        space = SearchSpace(c.shape)
        print(f"\n{n}x{n}: optimum {to_goal[si]:.2f} over {len(best)} cells; first penalised search "
              f"(strength {strength}, radius {radius:g} cells)")
        print(f"  {'variant':<26s} {'cpu s':>7s} {'expanded':>10s} {'share':>6s} {'penalised':>10s} {'true cost':>10s}")

        def one(label: str, hfield: np.ndarray, b: np.ndarray) -> None:
            t0 = time.thread_time()
            g, parent, expanded = run_search(w, c.shape, si, ti, length_weight=LW, hmode=H_FIELD, hfield=hfield,
                                             hskip=to_goal, hmax=hmax, bump=b, strength=strength, space=space)
            dt = time.thread_time() - t0
            route = cells_of(_trace(parent, si, ti), n)
            true = path_cost(c, route, length_weight=LW, lethal=DEFAULTS.lethal)
            penalised = float(g[ti])  # before reset() restores the space's g to inf
            space.reset()
            print(f"  {label:<26s} {dt:7.3f} {expanded:10d} {expanded / (n * n):6.1%} {penalised:10.2f} {true:10.2f}")

        for eps in a.eps:
            one("exact A*" if eps == 0 else f"weighted A*, eps {eps:g}", to_goal * (1.0 + eps), bump)
        rr, cc = np.divmod(np.arange(n * n), n)
        for d in a.free_ends:
            b = bump.copy()
            b[(np.hypot(rr - s[0], cc - s[1]) < d) | (np.hypot(rr - t[0], cc - t[1]) < d)] = 0.0
            one(f"no penalty {d} cells of s, t", to_goal, b)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
