"""Decoder "bilinear" (heads at 1/fusion_stride, logits resized) vs "unet" (heads at the LiDAR grid), side by side.

Speed: training steps/s (forward + backward + AdamW step of the network, CPU) at crop 64, batch 8,
and inference time of one 512 x 512 tile. Quality: both decoders train for the same fixed number
of steps on one small synthetic world (``synth`` + ``prepare``, made once under ``--work``) with
the default config's network, loss and data settings and the same seeds; on the validation scenes
the learned cost 1 - T is compared with the world's true cost: Spearman on passable cells
(lightning_trav.benchmark.agreement), mean cost on truly lethal cells, and the share of truly
lethal cells whose learned cost lies in the scene's top decile.

    nice -n 5 .venv/bin/python benchmarks/bench_decoder.py [--work DIR] [--steps 72] [--scenes 4]
        [--skip-speed | --skip-quality]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # this checkout first, before an installed copy (hence the E402 below)

from lightning_trav.benchmark.agreement import agreement  # noqa: E402
from lightning_trav.benchmark.external import load_external_costmap  # noqa: E402
from lightning_trav.data.scene import list_scenes, read_meta  # noqa: E402
from lightning_trav.data.training.dataset import RandomIndexSampler, SceneDataset, TravDataset  # noqa: E402
from lightning_trav.module import TravTask  # noqa: E402
from lightning_trav.priors import estimate_class_prior  # noqa: E402

DECODERS = ("bilinear", "unet")
CONFIG = ROOT / "configs" / "default.yaml"


def default_config() -> dict:
    """The default config's model and data init_args."""
    doc = yaml.safe_load(CONFIG.read_text())
    return {"model": doc["model"]["init_args"], "data": doc["data"]["init_args"]}


def make_task(decoder: str, prior: float, seed: int = 0) -> TravTask:
    """TravTask with the default network and loss, the given decoder and a fixed corridor prior."""
    cfg = default_config()["model"]
    torch.manual_seed(seed)
    net = dict(cfg["network"], decoder=decoder)
    return TravTask(network=net, loss=dict(cfg["loss"], prior=prior), predict_tile=int(cfg["predict_tile"]),
                    predict_overlap=int(cfg["predict_overlap"]))


def time_training(decoder: str, crop: int, batch: int, steps: int) -> float:
    """Steps/s of forward + backward + optimiser step on random inputs at (batch, crop)."""
    task = make_task(decoder, prior=0.1).train()
    net, s = task.net, task.net.image_scale
    opt = torch.optim.AdamW(net.parameters(), lr=1e-3)
    g = torch.Generator().manual_seed(0)
    image, lidar = torch.rand(batch, 3, crop * s, crop * s, generator=g), torch.rand(batch, 8, crop, crop, generator=g)
    start, goal = torch.rand(batch, 1, crop, crop, generator=g), torch.rand(batch, 1, crop, crop, generator=g)

    def step() -> None:
        out = net(image, lidar, start, goal)
        (out["traversability"].mean() + out["path_logits"].mean()).backward()
        opt.step()
        opt.zero_grad(set_to_none=True)

    step()  # warm-up (allocator, first-call overheads)
    t = time.perf_counter()
    for _ in range(steps):
        step()
    return steps / (time.perf_counter() - t)


def time_inference(decoder: str, side: int, reps: int) -> float:
    """Median seconds of one no-grad forward pass over a side x side tile."""
    net = make_task(decoder, prior=0.1).net.eval()
    s = net.image_scale
    image, lidar = torch.rand(1, 3, side * s, side * s), torch.rand(1, 8, side, side)
    times = []
    with torch.no_grad():
        net(image, lidar)
        for _ in range(reps):
            t = time.perf_counter()
            net(image, lidar)
            times.append(time.perf_counter() - t)
    return float(np.median(times))


def make_world(work: Path, n_scenes: int, seed: int) -> tuple[Path, Path]:
    """(raw root, scenes root) of a synthetic world, generated and prepared once under ``work``."""
    raw, scenes = work / "raw", work / "scenes"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    py = [sys.executable, "-m", "lightning_trav"]
    if not (raw / "truth").is_dir():
        subprocess.run([*py, "synth", "--out", str(raw), "--scenes", str(n_scenes), "--seed", str(seed),
                        "--workers", "1", "--quiet"], check=True, env=env)
    if not (scenes / "index.json").is_file():
        subprocess.run([*py, "prepare", "--raw", str(raw), "--out", str(scenes), "--workers", "1", "--no-progress"],
                       check=True, env=env)
    return raw, scenes


def split(scenes: Path, n_val: int) -> dict[str, list[Path]]:
    """The last ``n_val`` scenes (sorted by id) validate, the others train."""
    dirs = sorted(list_scenes(scenes), key=lambda p: p.name)
    return {"train": dirs[:-n_val], "val": dirs[-n_val:]}


def corridor_prior(ds: TravDataset, loss_cfg: dict, n: int = 128) -> float:
    """Pi from fixed-seed training crops, as TravDataModule.class_prior estimates it."""
    radius = int(loss_cfg.get("corridor_radius", 5))
    idx = np.random.default_rng(12345).integers(0, 2**62, size=n)
    return float(estimate_class_prior([ds[int(i)]["traj_mask"] for i in idx], radius=radius))


def train(decoder: str, ds: TravDataset, prior: float, steps: int, batch: int, steps_per_epoch: int) -> TravTask:
    """``steps`` optimiser steps of the default objective (alpha ramps as in fit); returns the task in eval mode."""
    task = make_task(decoder, prior)
    cfg = default_config()["model"]
    opt = torch.optim.AdamW([p for p in task.parameters() if p.requires_grad], lr=float(cfg["lr"]),
                            weight_decay=float(cfg["weight_decay"]))
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda i: 0.5 * (1 + np.cos(np.pi * min(1.0, i / steps))))
    sampler = RandomIndexSampler(steps * batch, seed=0)
    loader = torch.utils.data.DataLoader(ds, batch_size=batch, sampler=sampler, num_workers=0)
    task.train()
    for i, b in enumerate(loader):
        out = task(b["image"], b["lidar"], b["start"], b["goal"])
        terms = task.loss(out, b, epoch=i / steps_per_epoch)
        terms["total"].backward()
        opt.step()
        sched.step()
        opt.zero_grad(set_to_none=True)
    return task.eval()


def score(task: TravTask, val_dirs: list[Path], raw: Path) -> dict[str, float]:
    """Mean over validation scenes of Spearman, cost on lethal cells and the lethal top-decile share."""
    pred = SceneDataset(val_dirs, image_scale=int(task.net.image_scale))
    rows = []
    for i, d in enumerate(val_dirs):
        item = pred[i]
        with torch.no_grad():
            cost = 1.0 - task.predict_scene(np.asarray(item["image"]), np.asarray(item["lidar"]))
        truth = load_external_costmap(raw / "truth" / f"{read_meta(d).scene_id}_cost.tif", read_meta(d).scene_grid)
        row = agreement(cost, truth)
        both = np.isfinite(cost) & np.isfinite(truth)
        lethal = both & (truth >= 1.0)
        top = cost >= np.quantile(cost[both], 0.9)
        row["lethal_top_decile"] = float(top[lethal].mean()) if lethal.any() else float("nan")
        row["lethal_share"] = float(lethal.sum() / max(1, both.sum()))
        rows.append(row)
    keys = ("spearman", "cost_on_lethal", "lethal_top_decile", "lethal_share")
    return {k: float(np.nanmean([r[k] for r in rows])) for k in keys}


def main(argv: list[str] | None = None) -> int:
    """Run both measurements and print them side by side."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--work", type=Path, default=ROOT / "runs" / "bench_decoder", help="world and outputs")
    p.add_argument("--scenes", type=int, default=4, help="synthetic scenes (the last --val validate)")
    p.add_argument("--val", type=int, default=1, help="validation scenes")
    p.add_argument("--world-seed", type=int, default=0)
    p.add_argument("--steps", type=int, default=72, help="training steps per decoder in the quality check")
    p.add_argument("--speed-steps", type=int, default=8, help="timed training steps per decoder")
    p.add_argument("--skip-speed", action="store_true", help="only the quality check")
    p.add_argument("--skip-quality", action="store_true", help="only the speed check")
    args = p.parse_args(argv)
    data = default_config()["data"]
    crop, batch = int(data["crop"]), int(data["batch_size"])
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, load average {os.getloadavg()[0]:.1f}")
    if not args.skip_speed:
        print("\n| decoder | train steps/s (CPU, crop 64, batch 8) | inference 512x512 (s) |\n|---|---|---|")
    for dec in DECODERS if not args.skip_speed else ():
        sps = time_training(dec, crop, batch, args.speed_steps)
        inf = time_inference(dec, 512, reps=3)
        print(f"| {dec} | {sps:.2f} | {inf:.3f} |", flush=True)
    if args.skip_quality:
        return 0
    raw, scenes = make_world(args.work, args.scenes, args.world_seed)
    parts = split(scenes, args.val)
    ds = TravDataset(parts["train"], crop=crop, image_scale=int(default_config()["model"]["network"]["image_scale"]),
                     train=True, samples_per_epoch=args.steps * batch, seed=0)
    prior = corridor_prior(ds, default_config()["model"]["loss"])
    steps_per_epoch = max(1, int(data["samples_per_epoch"]) // batch)
    print(f"\nworld: {args.scenes} scenes (seed {args.world_seed}) under {args.work}; "
          f"train {[d.name for d in parts['train']]}, val {[d.name for d in parts['val']]}; pi = {prior:.4f}; "
          f"{args.steps} steps of batch {batch} (= {args.steps / steps_per_epoch:.1f} default epochs), cosine lr")
    print("\n| decoder | train time (s) | Spearman vs true cost | mean cost on lethal cells | lethal cells in "
          "top-decile cost | lethal share of cells |\n|---|---|---|---|---|---|")
    results = {}
    for dec in DECODERS:
        t = time.perf_counter()
        task = train(dec, ds, prior, args.steps, batch, steps_per_epoch)
        dt = time.perf_counter() - t
        r = score(task, parts["val"], raw)
        results[dec] = dict(r, train_s=dt)
        print(f"| {dec} | {dt:.0f} | {r['spearman']:.3f} | {r['cost_on_lethal']:.3f} | {r['lethal_top_decile']:.3f} | "
              f"{r['lethal_share']:.3f} |", flush=True)
    (args.work / "results.json").write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
