"""Which way each loss term pulls T, per land-cover class of a synthetic world: the why of the learning curves.

    PYTHONPATH=. python benchmarks/loss_pull_on_t.py CKPT SCENES_ROOT SPLIT_FILE [N_BATCHES]

For training crops of the default data settings (crop 64, batch 8, augmentation on), the
model of CKPT (its hyperparameters, its weights) or, with ``--init``, the same configuration
untrained, is run forward and each weighted loss term (the anchors and priors at their full
weight, alpha = 1) is differentiated with respect to T's logit, the one tensor both T and the
path head's coupling read (a zero probe added to it). The descent direction -dL/dlogit is summed
per class of cells (``lightning_trav.synth.classes``, rebuilt from the world's generator) and
printed per cell, scaled by the crop's cell count (so a masked-mean term on every cell would
give about its weight): > 0 raises T there, < 0 lowers it. Beside it: the class's mean T of the
model and the true T = 1 - true cost, i.e. which way the truth wants T to go.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch

from lightning_trav.benchmark.external import load_external_costmap
from lightning_trav.data.scene import load_scene
from lightning_trav.data.training.datamodule import TravDataModule
from lightning_trav.data.training.dataset import apply_transform
from lightning_trav.losses.trav_loss import AUX_TERMS
from lightning_trav.module import TravTask
from lightning_trav.route_validation import truth_path
from lightning_trav.synth.classes import CLASSES, scene_classes, truth_dir_of

GROUPS = (*CLASSES, "lethal", "corridor", "unlabeled")


def main() -> int:
    """Print the per-class pull of each term on T's logit."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("ckpt", type=Path)
    ap.add_argument("scenes_root", type=Path)
    ap.add_argument("split_file", type=Path)
    ap.add_argument("n_batches", type=int, nargs="?", default=8)
    ap.add_argument("--init", action="store_true", help="the checkpoint's configuration, untrained (seed 0)")
    args = ap.parse_args()
    torch.manual_seed(0)
    trained = TravTask.load_from_checkpoint(args.ckpt, map_location="cpu")
    task = TravTask(**trained.hparams) if args.init else trained
    task.loss.set_prior(float(trained.class_prior))
    task.train()  # dropout/batch-norm as in training; no optimiser step is taken
    dm = TravDataModule(str(args.scenes_root), crop=64, batch_size=8, split_file=str(args.split_file), seed=1,
                        samples_per_epoch=8 * args.n_batches, image_scale=int(task.net.image_scale))
    dm.setup("fit")
    scenes = {d.name: load_scene(d, with_rgb=False) for d in dm.split_dirs("train")}
    masks, true_t = {}, {}
    for sid, s in scenes.items():
        tp = truth_path(s)
        masks[sid] = scene_classes(truth_dir_of(tp), sid, s.grid)
        true_t[sid] = 1.0 - load_external_costmap(tp, s.grid)
    weights = asdict(task.loss.weights)
    push: dict[str, dict[str, float]] = {}
    cells = dict.fromkeys(GROUPS, 0)
    t_sum, truth_sum = dict.fromkeys(GROUPS, 0.0), dict.fromkeys(GROUPS, 0.0)
    net = task.net
    orig = net.prior_logit.forward
    for batch in dm.train_dataloader():
        b, _, h, w = batch["lidar"].shape
        probe = torch.zeros(b, 1, h, w, requires_grad=True)
        net.prior_logit.forward = lambda lidar, _p=probe: orig(lidar) + _p  # T's full logit + 0
        out = task(batch["image"], batch["lidar"], batch["start"], batch["goal"])
        terms = task.loss(out, batch, epoch=task.loss.warmup_epochs)  # alpha = 1: every term at its weight
        group = {}
        for i in range(b):
            sid, (r0, c0, n, _) = batch["scene"][i], batch["window"][i].tolist()
            t = int(batch["transform"][i])
            for g in (*CLASSES, "lethal"):
                m = np.zeros((n, n), bool)
                src = masks[sid][g][r0 : r0 + n, c0 : c0 + n]
                m[: src.shape[0], : src.shape[1]] = src
                group.setdefault(g, []).append(apply_transform(m, t))
            tt = np.full((n, n), np.nan, np.float32)
            src = true_t[sid][r0 : r0 + n, c0 : c0 + n]
            tt[: src.shape[0], : src.shape[1]] = src
            group.setdefault("_truth", []).append(apply_transform(tt, t))
        from lightning_trav.priors import corridor_mask

        corridor = corridor_mask(batch["traj_mask"].float(), task.loss.corridor_radius)[:, 0].numpy() > 0
        sel = {g: np.stack(group[g]) for g in (*CLASSES, "lethal")}
        sel["corridor"], sel["unlabeled"] = corridor, ~corridor
        truth = np.stack(group["_truth"])
        trav = out["traversability"][:, 0].detach().numpy()
        for g, m in sel.items():
            ok = m & np.isfinite(truth)
            cells[g] += int(ok.sum())
            t_sum[g] += float(trav[ok].sum())
            truth_sum[g] += float(truth[ok].sum())
        scale = b * h * w
        for k, v in terms.items():
            if k in ("total", "alpha", "pu_delta") or not weights.get(k):
                continue
            (g,) = torch.autograd.grad(weights[k] * v, probe, retain_graph=True)
            d = -g[:, 0].numpy() * scale
            for grp, m in sel.items():
                ok = m & np.isfinite(truth)
                push.setdefault(k, dict.fromkeys(GROUPS, 0.0))[grp] += float(d[ok].sum())
    net.prior_logit.forward = orig
    what = "untrained" if args.init else str(args.ckpt)
    print(f"Pull of each weighted term on T's logit (descent direction x cells per batch; > 0 raises T), {what}, "
          f"{args.n_batches} batches of training crops; anchors/priors at alpha = 1 (ramped from 0 over "
          f"{task.loss.warmup_epochs:g} epochs in training)\n")
    terms_shown = list(push)
    print("| class | share | T (model) | T (truth) | " + " | ".join(terms_shown) + " | sum | sum without aux |")
    print("|---|---|---|---|" + "---|" * (len(terms_shown) + 2))
    total = sum(cells[g] for g in CLASSES)
    for g in GROUPS:
        n = cells[g]
        if not n:
            continue
        vals = [push[k][g] / n for k in terms_shown]
        no_aux = sum(push[k][g] / n for k in terms_shown if k not in AUX_TERMS)
        print(f"| {g} | {100 * n / total:.1f} % | {t_sum[g] / n:.3f} | {truth_sum[g] / n:.3f} | "
              + " | ".join(f"{v:+.3f}" for v in vals) + f" | {sum(vals):+.3f} | {no_aux:+.3f} |")
    return 0 if math.isfinite(total) else 1


if __name__ == "__main__":
    raise SystemExit(main())
