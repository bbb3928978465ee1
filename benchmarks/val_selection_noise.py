"""Does the validation set resolve what checkpoint selection acts on? Paired per-drive d_F between epochs.

    PYTHONPATH=. python benchmarks/val_selection_noise.py CKPT_DIR SCENES_ROOT SPLIT_FILE [N_ROUTES]

CKPT_DIR holds one checkpoint per epoch (``epoch=N.ckpt``, e.g. a ModelCheckpoint with
``save_top_k: -1``); the untrained configuration of the first one is scored as epoch -1 (with
``t_param: residual_prior`` its T is the priors map). Each is scored on the validation routes
exactly as ``fit`` scores them (``route_validation.score_routes``, K = 4); printed per epoch: mean
d_F@1 and d_F@K, the s.e. of d_F@1 over the drives, and against the epoch with the lowest mean
d_F@1 (what ``fit`` selects) the paired mean difference, its s.e. over the drives and the number
of drives at which that difference would be two standard errors.
"""

from __future__ import annotations

import math
import re
import sys
from pathlib import Path

import numpy as np
import torch

from lightning_trav.data.training.splits import load_split_file
from lightning_trav.module import TravTask
from lightning_trav.route_validation import score_routes, select_routes


def main(argv: list[str]) -> int:
    """Print the per-epoch table."""
    folder, root, split_file = (Path(a) for a in argv[:3])
    n_routes = int(argv[3]) if len(argv) > 3 else 16
    ckpts = sorted(folder.glob("epoch=*.ckpt"), key=lambda p: int(re.search(r"epoch=(\d+)", p.name).group(1)))
    routes = select_routes([root / s for s in load_split_file(split_file)["val"]], n_routes)
    first = TravTask.load_from_checkpoint(ckpts[0], map_location="cpu")
    torch.manual_seed(0)
    models = [(-1, TravTask(**first.hparams))]
    models += [(int(re.search(r"epoch=(\d+)", p.name).group(1)), TravTask.load_from_checkpoint(p, map_location="cpu"))
               for p in ckpts]
    per = {}
    for epoch, task in models:
        task.eval()
        with torch.no_grad():
            s = score_routes(task._predict_loaded_scene, routes, task.constraints, truth="auto")
        per[epoch] = s
    if any(s.failed for s in per.values()):  # scores are in route order: a failure would shift the pairs
        print("error: some routes were not planned; the per-drive pairing needs every route", file=sys.stderr)
        return 1
    n = len(routes)
    best = min((e for e in per if e >= 0), key=lambda e: per[e].mean)
    b = np.array(per[best].d_frechet_m[:n])
    print(f"{len(routes)} validation drives; selected (lowest mean d_F@1 among trained epochs): epoch {best}\n")
    print("| epoch | d_F@1 (m) | s.e. | d_F@K (m) | Spearman vs truth | minus selected, paired (m) | s.e. of the "
          "difference | drives for 2 s.e. |")
    print("|---|---|---|---|---|---|---|---|")
    for e, s in per.items():
        d = np.array(s.d_frechet_m[:n]) - b
        se = float(d.std(ddof=1) / math.sqrt(n)) if n > 1 else math.nan
        need = "-" if e == best or d.mean() == 0 else f"{math.ceil((2 * d.std(ddof=1) / abs(d.mean())) ** 2)}"
        print(f"| {e} | {s.mean:.2f} | {s.se:.2f} | {s.mean_k:.2f} | {s.truth_mean('spearman'):.3f} | "
              f"{d.mean():+.2f} | {se:.2f} | {need} |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
