"""CPU seconds of one route validation: K = 1 d_F@1 only (before) vs d_F@1 + d_F@K (K = 4) + truth agreement (now).

    PYTHONPATH=. python benchmarks/bench_route_validation.py CKPT SCENES_ROOT SPLIT_FILE [N_ROUTES]

The validation scenes' routes (``val_routes``, default 16) are scored the way ``fit`` scores them
at every validation end, with the model of CKPT; both settings run in this process one after
the other (the T maps predicted once and reused, so the figures are the planning and truth
costs; the prediction's own time is printed beside them). CPU time (``time.process_time``), so a
shared machine's load changes the figures less than wall time would.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import torch

from lightning_trav.data.scene import load_scene
from lightning_trav.data.training.splits import load_split_file
from lightning_trav.module import TravTask
from lightning_trav.route_validation import score_routes, select_routes


def main(argv: list[str]) -> int:
    """Print CPU seconds per validation of both settings."""
    ckpt, root, split_file = argv[:3]
    n_routes = int(argv[3]) if len(argv) > 3 else 16
    task = TravTask.load_from_checkpoint(ckpt, map_location="cpu").eval()
    dirs = [Path(root) / s for s in load_split_file(split_file)["val"]]
    routes = select_routes(dirs, n_routes)
    cache: dict = {}

    def predict(scene):
        if scene.scene_id not in cache:
            t0 = time.process_time()
            with torch.no_grad():
                cache[scene.scene_id] = task._predict_loaded_scene(scene)
            cache["_seconds"] = cache.get("_seconds", 0.0) + time.process_time() - t0
        return cache[scene.scene_id]

    for d in {q.scene_dir for q in routes}:  # predict first: both settings then time planning only
        predict(load_scene(d))
    pred_s = cache.pop("_seconds")
    out = {}
    settings = (("before: K=1, no truth", {"k": 1, "truth": None}), ("now: K=4 + truth", {"k": 4, "truth": "auto"}))
    for name, kw in settings:
        t0 = time.process_time()
        s = score_routes(predict, routes, task.constraints, **kw)
        out[name] = (time.process_time() - t0, s)
    print(f"{len(routes)} routes on {len({q.scene_dir for q in routes})} validation scenes; T prediction "
          f"{pred_s:.1f} CPU s (the same in both, not in the figures below)")
    for name, (sec, s) in out.items():
        print(f"  {name}: {sec:.1f} CPU s (scene loading + planning + scoring); d_F@1 {s.mean:.2f} m, d_F@K "
              f"{s.mean_k:.2f} m, s.e. {s.se:.2f} m, truth scenes {len(s.truth)}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
