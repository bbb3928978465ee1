"""What T looks like before any training, per parametrisation, on a prepared world with true costs.

For ``t_param`` "free" (the default) and "residual_prior" it builds the default config's network
untrained (seed 0), predicts every scene by the tiled whole-scene inference that ``predict`` and
the benchmark use, and prints per scene: T's mean, std and 2-98 % range, Spearman rho of 1 - T
with the true cost (``benchmark.agreement``, passable cells) and, for "residual_prior", the largest
|T - P| with P = the network's priors blend on the whole scene. The benchmark's ``priors`` row
(whole-scene 95th percentile height normalisation) is scored beside them.
    PYTHONPATH=. python benchmarks/t_at_init.py runs/rq/unseen
(WORLD holds scenes/ and raw/truth/{scene}_cost.tif, as benchmarks/route_quality.sh makes them.)
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import torch

from lightning_trav.benchmark.agreement import agreement
from lightning_trav.benchmark.baselines import priors_costmap
from lightning_trav.benchmark.external import load_external_costmap
from lightning_trav.data.channels import build_lidar_stack
from lightning_trav.data.scene import load_scene
from lightning_trav.models.prior_logit import PriorLogit
from lightning_trav.module import TravTask

NET = {"image_encoder": "small_cnn", "image_scale": 2, "fusion_stride": 4, "trav_coupling": True, "decoder": "unet"}


def main(world: Path) -> None:
    """Print one line per (scene, map)."""
    tasks = {}
    for t_param in ("free", "residual_prior"):
        torch.manual_seed(0)
        tasks[t_param] = TravTask(network={**NET, "t_param": t_param}, predict_tile=256, predict_overlap=32).eval()
    print("| scene | map | T mean | T std | T 2-98 % | Spearman(1 - T, true cost) | max abs(T - P) |")
    print("|---|---|---|---|---|---|---|")
    for d in sorted(p for p in (world / "scenes").iterdir() if (p / "meta.json").is_file()):
        scene = load_scene(d)
        # the oracle as the benchmark reads it: reprojected onto the scene grid
        truth = load_external_costmap(world / "raw" / "truth" / f"{scene.scene_id}_cost.tif", scene.grid)
        valid = scene.rasters["valid"].astype(bool)
        lidar = torch.from_numpy(build_lidar_stack(scene.rasters, scene.meta.height_offset))[None]
        with torch.no_grad():
            p = PriorLogit().prior(lidar)[0, 0].numpy()
        maps = {"priors row": 1.0 - priors_costmap(scene)}
        for t_param, task in tasks.items():
            with torch.no_grad():
                maps[f"{t_param} (step 0)"] = task._predict_loaded_scene(scene)
        for name, t in maps.items():
            tv = t[valid]
            lo, hi = np.percentile(tv, [2, 98])
            rho = agreement(np.where(valid, 1.0 - t, np.nan), truth)["spearman"]
            dp = f"{np.abs(t - p)[valid].max():.2e}" if name.startswith("residual") else "-"
            print(f"| {scene.scene_id} | {name} | {tv.mean():.3f} | {tv.std():.3f} | {lo:.3f}-{hi:.3f} | "
                  f"{rho:.3f} | {dp} |")


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "runs/rq/unseen"))
