"""Training-step time of the MaxEnt IRL objective side by side with the paper's nnPU, on this CPU.

Both rows use the default config's network (small CNN, image_scale 2, randomly initialised) and
variant D's anchors/priors; only ``loss.objective`` differs. Per row: the loss alone (forward +
backward on fixed network outputs) and a whole training step (network forward, loss, backward,
AdamW step), median of --repeat after one warm-up, at --crop cells and --batch crops. The crops
hold one random 8-connected trajectory each, from the left edge to the right, as training crops
do (one trajectory with its start and goal heatmaps).

    .venv/bin/python benchmarks/bench_irl_loss.py [--crop 64] [--batch 8] [--repeat 5] [--threads N]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np
import torch
import yaml

from lightning_trav.data.training.heatmaps import gaussian_heatmap
from lightning_trav.losses import TravLoss
from lightning_trav.losses.maxent_irl import default_iterations
from lightning_trav.models.network import build_network

ROOT = Path(__file__).resolve().parents[1]


def random_batch(crop: int, batch: int, seed: int = 0) -> dict[str, torch.Tensor]:
    """Crops with random inputs and one left-to-right 8-connected trajectory each."""
    rng = np.random.default_rng(seed)
    mask = np.zeros((batch, 1, crop, crop), np.float32)
    start, goal = np.zeros_like(mask), np.zeros_like(mask)
    for b in range(batch):
        r = int(rng.integers(crop // 4, 3 * crop // 4))
        cells = []
        for c in range(crop):
            r = int(np.clip(r + rng.integers(-1, 2), 0, crop - 1))
            cells.append((r, c))
        for rc in cells:
            mask[b, 0, rc[0], rc[1]] = 1.0
        start[b, 0], goal[b, 0] = gaussian_heatmap((crop, crop), cells[0]), gaussian_heatmap((crop, crop), cells[-1])
    lidar = rng.uniform(0, 1, (batch, 8, crop, crop)).astype(np.float32)
    lidar[:, 7] = 1.0
    t = torch.from_numpy
    return {
        "image": t(rng.uniform(0, 1, (batch, 3, 2 * crop, 2 * crop)).astype(np.float32)),
        "lidar": t(lidar), "start": t(start), "goal": t(goal), "traj_mask": t(mask), "traj_agg": t(mask.copy()),
    }


def median_ms(fn, repeat: int) -> float:
    """Median wall time of ``fn()`` in ms over ``repeat`` calls, after one warm-up call."""
    fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times)


def main() -> None:
    """Print the table: loss-only and full-step times per objective, and the IRL/nnPU ratios."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--crop", type=int, default=64)
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--threads", type=int, default=None, help="torch intra-op threads (default: torch's)")
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    cfg = yaml.safe_load((ROOT / "configs" / "default.yaml").read_text())
    net_kwargs = cfg["model"]["init_args"]["network"]
    batch = random_batch(args.crop, args.batch)
    rows = {}
    for objective in ("nnpu", "maxent_irl"):
        torch.manual_seed(0)
        net = build_network(**net_kwargs)
        loss = TravLoss(objective=objective, prior=0.15)
        opt = torch.optim.AdamW(net.parameters(), lr=1e-3)
        with torch.no_grad():
            out0 = net(batch["image"], batch["lidar"], batch["start"], batch["goal"])
            fixed = {k: v.detach() for k, v in out0.items()}

        def loss_only() -> None:
            out = {k: v.clone().requires_grad_(True) for k, v in fixed.items()}
            loss(out, batch, epoch=5.0)["total"].backward()

        def step() -> None:
            opt.zero_grad()
            out = net(batch["image"], batch["lidar"], batch["start"], batch["goal"])
            loss(out, batch, epoch=5.0)["total"].backward()
            opt.step()

        rows[objective] = (median_ms(loss_only, args.repeat), median_ms(step, args.repeat))
    n_iter = max(default_iterations(args.crop, args.crop), int(batch["traj_mask"].flatten(1).sum(1).max()))
    print(f"crop {args.crop}, batch {args.batch}, torch threads {torch.get_num_threads()}, "
          f"median of {args.repeat}; IRL: {n_iter} soft backups on 2 x {args.batch} grids")
    print(f"{'objective':<12}{'loss fwd+bwd (ms)':>20}{'train step (ms)':>18}")
    for name, (lo, st) in rows.items():
        print(f"{name:<12}{lo:>20.1f}{st:>18.1f}")
    (lo0, st0), (lo1, st1) = rows["nnpu"], rows["maxent_irl"]
    print(f"{'irl / nnpu':<12}{lo1 / lo0:>19.1f}x{st1 / st0:>17.2f}x")


if __name__ == "__main__":
    main()
