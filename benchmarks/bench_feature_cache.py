"""Training steps/s with a frozen ViT (DINOv3 family, small size) with and without the feature cache.

Same data, same seeds, same model: one run encodes every crop in every step (no cache), the
other serves crops seen before from ``FeatureCache``. Crop origins snap to ``--stride`` cells
(what TravDataModule does for frozen encoders), so windows repeat across epochs; the cache's
hit rate, and with it the speed-up, grows epoch by epoch. Prints one line per epoch, side by side.

    .venv/bin/python benchmarks/bench_feature_cache.py [--scenes DIR] [--epochs 3] [--steps 16]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import torch
from torch.utils.data import DataLoader

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # run as a script from a checkout: this tree's package first

from lightning_trav.data.training.dataset import RandomIndexSampler, TravDataset  # noqa: E402
from lightning_trav.data.training.splits import scene_split  # noqa: E402
from lightning_trav.models.dinov3 import create_dinov3  # noqa: E402
from lightning_trav.module import TravTask  # noqa: E402

# ViT-S/16-sized DINOv3 (timm vit_small_patch16_dinov3 defaults: 384-d, 12 blocks, 6 heads).
VARIANT = "dinov3_vits16"


def make_task(weights: Path, cache: bool, image_scale: int) -> TravTask:
    """TravTask with a frozen random DINOv3-S backbone read from ``weights``."""
    torch.manual_seed(0)
    net = {"image_encoder": VARIANT, "weights": str(weights), "image_scale": image_scale, "tile": None,
           "encoder_kwargs": {"fpn_width": 64}}
    return TravTask(network=net, loss={"variant": "D", "prior": 0.1}, feature_cache=cache, feature_cache_gb=4.0)


class Trainer:
    """One setting's model, optimiser and loader; ``epoch(e)`` runs one epoch of optimiser steps."""

    def __init__(self, task: TravTask, ds: TravDataset, steps: int, batch: int) -> None:
        self.task = task.train()
        self.opt = torch.optim.AdamW([p for p in task.parameters() if p.requires_grad], lr=1e-3)
        self.sampler = RandomIndexSampler(steps * batch, seed=0)
        self.loader = DataLoader(ds, batch_size=batch, sampler=self.sampler, num_workers=0)
        self.steps = steps

    def epoch(self, e: int) -> tuple[float, float]:
        """(steps/s, cache hit rate) of epoch ``e``."""
        self.sampler.set_epoch(e)
        c = self.task.feature_cache
        h0, m0 = (c.hits, c.misses) if c is not None else (0, 0)
        t = time.perf_counter()
        for b in self.loader:
            feats = self.task._image_feats(b)
            res = self.task.net(b["image"], b["lidar"], b["start"], b["goal"], image_feats=feats)
            loss = self.task.loss(res, b, epoch=float(e))["total"]
            self.opt.zero_grad(set_to_none=True)
            loss.backward()
            self.opt.step()
        dt = time.perf_counter() - t
        if c is None:
            return self.steps / dt, 0.0
        n = (c.hits - h0) + (c.misses - m0)
        return self.steps / dt, (c.hits - h0) / max(1, n)


def main() -> None:
    """Run both settings on the same scenes and print them side by side."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=Path, default=None, help="prepared scenes (default: 3 generated 96x96 scenes)")
    ap.add_argument("--epochs", type=int, default=3)
    ap.add_argument("--steps", type=int, default=16, help="optimiser steps per epoch")
    ap.add_argument("--batch", type=int, default=4)
    ap.add_argument("--crop", type=int, default=48)
    ap.add_argument("--stride", type=int, default=48, help="crop-origin quantum (cells)")
    ap.add_argument("--image-scale", type=int, default=4, help="imagery px per cell (crop 48 x 4 = 192 px)")
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        scenes = args.scenes
        if scenes is None:
            from tests.helpers.scenes import make_prepared_scenes

            scenes = tmp / "scenes"
            make_prepared_scenes(scenes, n_scenes=3, size=96, seed=0, img_factor=2)
        from safetensors.torch import save_file

        torch.manual_seed(0)
        backbone = create_dinov3(VARIANT)
        weights = tmp / "dinov3_vits16_random.safetensors"
        save_file({k: v.contiguous() for k, v in backbone.state_dict().items()}, str(weights))
        ds = TravDataset(scene_split(scenes, "all"), crop=args.crop, image_scale=args.image_scale,
                         window_stride=args.stride, samples_per_epoch=args.steps * args.batch)
        keys = sum(len({(max(0, min(r, s.grid.height - args.crop)) // args.stride,
                         max(0, min(c, s.grid.width - args.crop)) // args.stride)
                        for r in range(s.grid.height) for c in range(s.grid.width)}) for s in ds.scenes) * 8
        print(f"frozen {VARIANT} ({sum(p.numel() for p in backbone.parameters()) / 1e6:.1f} M params), "
              f"imagery {args.crop * args.image_scale} px, batch {args.batch}, {args.steps} steps/epoch, "
              f"<= {keys} distinct (window, transform) keys, {torch.get_num_threads()} threads")
        base = Trainer(make_task(weights, False, args.image_scale), ds, args.steps, args.batch)
        cached = Trainer(make_task(weights, True, args.image_scale), ds, args.steps, args.batch)
        print(f"{'epoch':>5} {'no cache steps/s':>17} {'cache steps/s':>14} {'hit rate':>9} {'speed-up':>9}",
              flush=True)
        # Epochs of the two settings alternate, so a change in machine load hits both alike.
        for e in range(args.epochs):
            b, _ = base.epoch(e)
            c, h = cached.epoch(e)
            print(f"{e:>5} {b:>17.3f} {c:>14.3f} {h:>9.0%} {c / b:>8.2f}x", flush=True)


if __name__ == "__main__":
    main()
