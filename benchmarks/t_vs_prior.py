"""How far trained maps moved T from the LiDAR priors P, and where: a uniform shift or structure.

    PYTHONPATH=. python benchmarks/t_vs_prior.py runs/rq/unseen NAME=CKPT [NAME=CKPT ...]

Per checkpoint, over the valid cells of every scene of WORLD (scenes/ and raw/truth/{scene}_cost.tif,
as benchmarks/route_quality.sh makes them), with T the whole-scene tiled prediction (what the
benchmark plans on) and P the network's priors blend (models/prior_logit.py): the mean of T - P
(the shift), its standard deviation about that mean (what is not a shift), and the mean of T - P
on OSM-track cells and on cells whose true cost is low (< 0.3) or high (>= 0.6). A correction that
is only a shift has the same mean T - P in every group; Spearman of 1 - T with the true cost is
printed beside them.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import torch

from lightning_trav.benchmark.agreement import agreement
from lightning_trav.benchmark.external import load_external_costmap
from lightning_trav.data.channels import build_lidar_stack
from lightning_trav.data.scene import load_scene
from lightning_trav.models.prior_logit import PriorLogit
from lightning_trav.module import TravTask
from lightning_trav.priors import CH


def main(world: Path, specs: list[str]) -> None:
    """Print one row per checkpoint (all scenes' valid cells pooled)."""
    tasks = {s.split("=", 1)[0]: TravTask.load_from_checkpoint(s.split("=", 1)[1], map_location="cpu",
                                                               weights_only=False).eval() for s in specs}
    acc: dict = {name: {k: [] for k in ("d", "track", "low", "high", "rho")} for name in ["P", *tasks]}
    for d in sorted(p for p in (world / "scenes").iterdir() if (p / "meta.json").is_file()):
        scene = load_scene(d)
        truth = load_external_costmap(world / "raw" / "truth" / f"{scene.scene_id}_cost.tif", scene.grid)
        stack = build_lidar_stack(scene.rasters, scene.meta.height_offset)
        valid = scene.rasters["valid"].astype(bool) & np.isfinite(truth)
        track = stack[CH["osm_track"]] > 0.5
        with torch.no_grad():
            p = PriorLogit().prior(torch.from_numpy(stack)[None])[0, 0].numpy()
        maps = {"P": p}
        for name, task in tasks.items():
            with torch.no_grad():
                maps[name] = task._predict_loaded_scene(scene)
        for name, t in maps.items():
            dt = t - p
            a = acc[name]
            a["d"].append(dt[valid])
            a["track"].append(dt[valid & track])
            a["low"].append(dt[valid & (truth < 0.3)])
            a["high"].append(dt[valid & (truth >= 0.6)])
            a["rho"].append(agreement(np.where(valid, 1.0 - t, np.nan), truth)["spearman"])
    print("| map | mean T - P (shift) | std of T - P | on OSM tracks | true cost < 0.3 | >= 0.6 | Spearman |")
    print("|---|---|---|---|---|---|---|")
    for name, a in acc.items():
        d = np.concatenate(a["d"])
        g = {k: float(np.concatenate(a[k]).mean()) if sum(x.size for x in a[k]) else float("nan")
             for k in ("track", "low", "high")}
        print(f"| {name} | {d.mean():+.3f} | {d.std():.3f} | {g['track']:+.3f} | {g['low']:+.3f} | {g['high']:+.3f} "
              f"| {np.mean(a['rho']):.3f} |")


if __name__ == "__main__":
    main(Path(sys.argv[1]), sys.argv[2:])
