"""How many trajectories does the geometric weight sweep need (the `--tune-max-trajectories` default)?

One sweep scores every weighting of the simplex grid on every goal-directed trajectory of the
training world's train split (d_F of the optimal route, as `benchmark` tunes). Tuning on N
trajectories drawn by seed is then the argmin of the mean over those N columns, so many draws per
N cost nothing more. Each tuned weighting is scored out of sample on the unseen world's queries
by d_F@1 (the cheapest route: what the sweep optimises and what the robot drives). Printed per N:
the mean and spread over draws of that out-of-sample d_F@1, beside the reference N = all and
the sweep time per weighting and trajectory.

    python benchmarks/tune_size.py OUT [--sizes 5 10 20 30 60 0] [--draws 20] [--sweep-step 0.25] [--pool N]

OUT is a `benchmarks/route_quality.sh` results folder (train/scenes, train_split.json,
unseen/scenes, unseen_split.json).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from lightning_trav.benchmark.baselines import (
    SiteTrajectories,
    geometric_features,
    simplex_grid,
    sweep_scores,
)
from lightning_trav.benchmark.protocol import PlanSettings
from lightning_trav.benchmark.runner import RunConfig, queries
from lightning_trav.data.scene import load_scene
from lightning_trav.data.training.splits import scene_split


def _data(root: Path, split: str, split_file: Path, config: RunConfig) -> list[SiteTrajectories]:
    out = []
    for d in scene_split(root, split, split_file=split_file):
        sc = load_scene(d, with_rgb=False)
        out.append(SiteTrajectories(sc.scene_id, geometric_features(sc), sc.grid, queries(sc, config)))
    return out


def main() -> None:
    """Print the out-of-sample d_F@1 of the tuned geometric costmap against the tuning-set size."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path, help="benchmarks/route_quality.sh results folder")
    ap.add_argument("--sizes", type=int, nargs="+", default=[5, 10, 20, 30, 60, 0], help="N (0: all)")
    ap.add_argument("--draws", type=int, default=20, help="draws of N trajectories per size")
    ap.add_argument("--sweep-step", type=float, default=0.25)
    ap.add_argument("--pool", type=int, default=0,
                    help="sweep only this many train trajectories drawn by seed, the 'all' of the table (0: all)")
    args = ap.parse_args()
    config = RunConfig(progress=False)
    settings = PlanSettings()
    train = _data(args.out / "train" / "scenes", "train", args.out / "train_split.json", config)
    unseen = _data(args.out / "unseen" / "scenes", "test", args.out / "unseen_split.json", config)
    if args.pool > 0:  # the same draw the benchmark's cap makes, seed 0
        from lightning_trav.benchmark.runner import cap_trajectories

        train = cap_trajectories(train, args.pool, seed=0)
    grid = simplex_grid(train[0].features.shape[0], args.sweep_step)
    t0 = time.perf_counter()
    scores = sweep_scores(train, grid, settings)  # (M weightings, N trajectories)
    sweep_s = time.perf_counter() - t0
    n_all = scores.shape[1]
    rng = np.random.default_rng(0)
    picks: dict[int, list[int]] = {}
    for n in args.sizes:
        n = n_all if n <= 0 or n >= n_all else n
        draws = 1 if n == n_all else args.draws
        picks[n] = [int(np.argmin(scores[:, rng.choice(n_all, n, replace=False)].mean(axis=1))) for _ in range(draws)]
    chosen = sorted({i for v in picks.values() for i in v})
    t0 = time.perf_counter()
    test = dict(zip(chosen, sweep_scores(unseen, grid[chosen], settings).mean(axis=1)))  # out of sample
    eval_s = time.perf_counter() - t0
    n_test = sum(len(d.trajectories) for d in unseen)
    print(f"tuning: {n_all} goal-directed train-split trajectories of {len(train)} scenes x {len(grid)} weightings "
          f"({1000 * sweep_s / (n_all * len(grid)):.0f} ms per plan); scored on {n_test} unseen-world queries "
          f"({eval_s:.0f} s)")
    ref = test[picks[n_all][0]]
    print("\n| N tuning trajectories | draws | out-of-sample d_F@1 (m), mean | sd over draws | worst draw | "
          "mean - (N = all) | distinct weightings chosen |")
    print("|---|---|---|---|---|---|---|")
    for n, v in sorted(picks.items()):
        d = np.array([test[i] for i in v])
        print(f"| {n}{' (all)' if n == n_all else ''} | {len(v)} | {d.mean():.2f} | {d.std():.2f} | {d.max():.2f} | "
              f"{d.mean() - ref:+.2f} | {len(set(v))} |")


if __name__ == "__main__":
    main()
