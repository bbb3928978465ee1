"""Discrete Frechet timings: ours (numba, pruned anti-diagonal sweep) against the plain DP, one run.

The plain full-table Python DP is timed on a smaller size and extrapolated by N*M (it is
O(N M) with a constant per cell); the two are checked equal on that size.

    .venv/bin/python benchmarks/bench_frechet.py [--n 3000] [--dp-n 300] [--repeat 5]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
import psutil

from lightning_trav.planning import frechet
from lightning_trav.planning.frechet_distance import _frechet_sq
from lightning_trav.planning.frechet_distance import frechet_reference as frechet_dp


def walk(n: int, seed: int) -> np.ndarray:
    """A GPS-like random walk in metres (1 m steps with heading noise)."""
    rng = np.random.default_rng(seed)
    heading = np.cumsum(rng.normal(0, 0.15, n))
    return np.cumsum(np.stack([np.cos(heading), np.sin(heading)], axis=1), axis=0)


def best(fn, repeat: int) -> tuple[float, float, float]:
    """(best wall s, best CPU s of this thread, result): CPU time is the figure on an idle machine."""
    walls, cpus, out = [], [], None
    for _ in range(repeat):
        t, tc = time.perf_counter(), time.thread_time()
        out = fn()
        cpus.append(time.thread_time() - tc)
        walls.append(time.perf_counter() - t)
    return min(walls), min(cpus), out


def unpruned(p: np.ndarray, q: np.ndarray) -> float:
    """Our kernel with the pruning bound switched off (every cell of the table computed)."""
    a, b = (p, q) if len(p) >= len(q) else (q, p)
    ar = a[::-1]
    args = (ar[:, 0].copy(), ar[:, 1].copy(), b[:, 0].copy(), b[:, 1].copy())
    return math.sqrt(_frechet_sq(*args, np.inf))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=3000)
    ap.add_argument("--dp-n", type=int, default=300)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    n = args.n
    p = walk(n, 0)
    pairs = {
        # A route against a noisy copy of it: the benchmark's case (planned vs driven).
        "similar (copy + 2 m noise + 5 m shift)": (
            p, p + np.random.default_rng(1).normal(0.0, 2.0, p.shape) + [0.0, 5.0]),
        # Two unrelated walks: the pruning bound is loose, the whole table is computed.
        "unrelated (two independent walks)": (p, walk(n, 1)),
    }
    frechet(p[:10], p[:10])  # numba compile / cache load off the clock
    unpruned(p[:10], p[:10])
    print(f"cpu: {psutil.cpu_count()} logical cores, load avg {psutil.getloadavg()[0]:.2f}; best of {args.repeat}")
    print(f"  {'':<62s} {'wall ms':>9s} {'cpu ms':>9s}")
    for name, (a, b) in pairs.items():
        t, c, d = best(lambda a=a, b=b: frechet(a, b), args.repeat)
        tu, cu, du = best(lambda a=a, b=b: unpruned(a, b), args.repeat)
        assert d == du
        print(f"  ours, {name:<44s} {n}x{n}: {t * 1e3:9.1f} {c * 1e3:9.1f}   d_F = {d:.4f} m")
        print(f"  ours without the pruning bound (full table)       {n}x{n}: {tu * 1e3:9.1f} {cu * 1e3:9.1f}")
        k = args.dp_n
        t_dp, c_dp, d_dp = best(lambda a=a, b=b, k=k: frechet_dp(a[:k].tolist(), b[:k].tolist()), 1)
        d_small = frechet(a[:k], b[:k])
        assert d_small == d_dp, (d_small, d_dp)
        scale = (n / k) ** 2
        print(f"  plain Python DP (full table)                        {k}x{k}: {t_dp * 1e3:9.1f} {c_dp * 1e3:9.1f}"
              f"   ours {d_small:.6f} == DP {d_dp:.6f}")
        print(f"  plain Python DP, extrapolated x{scale:.0f}                {n}x{n}: {t_dp * scale * 1e3:9.0f} "
              f"{c_dp * scale * 1e3:9.0f}   ours is {c_dp * scale / c:.0f}x faster (cpu)")
    print(f"  memory: ours 3 x {n + 1} float64 = {3 * (n + 1) * 8 / 1024:.0f} KiB; "
          f"full table {n * n * 8 / 2**20:.0f} MiB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
