"""What the T-to-cost calibration adds on a world no model saw: learned and priors, uncalibrated vs calibrated.

On a ``benchmarks/route_quality.sh`` folder (``train/``, ``unseen/``, the split files and
``train_s<seed>`` fits), per seed: the fit's selected checkpoint is copied to
``OUT/cal_<split>/s<seed>.ckpt`` and calibrated there by ``lightning-trav calibrate`` on the
training world's ``SPLIT`` (env CAL_SPLIT: train, the default, or val: drives the network did not
fit), default grid; the LiDAR priors costmap is calibrated the same way (same drives, same grid,
same tuner: ``benchmark/calibrate.py`` on T = 1 - priors). One benchmark run
(``run_benchmark``, the benchmark CLI's engine, with route_quality.sh's settings: test split of the
unseen world, geometric tuned on the training world's train split, K = 4, the truth as oracle)
then scores every row on the same queries: ``s<seed>`` (1 - T, as before), ``cal_s<seed>``
(calibrated), ``priors``, ``priors_cal``, ``geometric``, ``truth``. Printed: per row d_F@1,
d_F@K over the queries every row planned, gap closed @1 / @K (table.csv), Spearman with the true
cost (mean over scenes; a monotone calibration leaves it unchanged), each calibration, and per
seed the paired Wilcoxon p of calibrated vs uncalibrated. Results in ``OUT/calibration_benchmark_<split>``.
    [CAL_SPLIT=val] PYTHONPATH=. python benchmarks/calibration_route_quality.py runs/rq [SEEDS...]
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from lightning_trav.benchmark.baselines import SiteTrajectories, priors_costmap
from lightning_trav.benchmark.calibrate import MAX_DRIVES, tune_calibration
from lightning_trav.benchmark.calibrate_cli import cli as calibrate
from lightning_trav.benchmark.external import parse_costmap_spec
from lightning_trav.benchmark.learned import LearnedCostmap
from lightning_trav.benchmark.runner import RunConfig, cap_trajectories, queries, run_benchmark
from lightning_trav.benchmark.stats import paired_wilcoxon
from lightning_trav.data.scene import load_scene
from lightning_trav.data.training.splits import scene_split
from lightning_trav.planning import PlannerSettings
from lightning_trav.runtime.calibration import IDENTITY, Calibration
from lightning_trav.runtime.constraints import Constraints, constraint_masks, cost_from_traversability


class PriorsRow:
    """The priors costmap as a learned-like row: C = (1 - P)^gamma planned at the calibration's length weight."""

    kind = "ablation"

    def __init__(self, name: str, calibration: Calibration) -> None:
        self.name, self.calibration = name, calibration

    def costmap(self, scene) -> np.ndarray:
        """Calibrated priors cost before the constraints."""
        return cost_from_traversability(1.0 - priors_costmap(scene), self.calibration)

    def planner_settings(self, base, given=None):
        """``base`` at the calibration's length weight."""
        return self.calibration.settings(base, given)


def tune_priors(rq: Path, constraints: Constraints, split: str) -> Calibration:
    """The priors' calibration on the training world's ``split`` (the drives calibrate uses)."""
    data = []
    dirs = scene_split(rq / "train/scenes", split, split_file=rq / "train_split.json")
    for d in dirs:
        scene = load_scene(d, with_rgb=False)
        q = queries(scene, RunConfig())
        if q:
            t = 1.0 - priors_costmap(scene)
            data.append(SiteTrajectories(scene.scene_id, t[None], scene.grid, q,
                                         constraint_masks(scene.rasters, constraints, str(scene.path))))
    data = cap_trajectories(data, MAX_DRIVES)
    return tune_calibration(data, PlannerSettings(k=1, mode="exact"),
                            tuned_on=f"{rq}/train/scenes split {split} ({len(dirs)} scenes)").calibration


def selected_checkpoint(run: Path) -> Path:
    """The checkpoint fit selected (checkpoints/best.txt), else last.ckpt."""
    best = run / "checkpoints" / "best.txt"
    if best.is_file() and (run / "checkpoints" / best.read_text().strip()).is_file():
        return run / "checkpoints" / best.read_text().strip()
    return run / "checkpoints" / "last.ckpt"


def main(rq: Path, seeds: list[str], split: str) -> None:
    """Calibrate, benchmark, print the table."""
    t0 = time.perf_counter()
    (rq / f"cal_{split}").mkdir(exist_ok=True)
    learned = []
    for s in seeds:
        src = selected_checkpoint(rq / f"train_s{s}")
        dst = rq / f"cal_{split}" / f"s{s}.ckpt"
        if not dst.is_file():
            shutil.copy(src, dst)
            assert calibrate(["--ckpt", str(dst), "--split", split, "--no-progress"]) == 0
        learned += [LearnedCostmap(src, name=f"s{s}"), LearnedCostmap(dst, name=f"cal_s{s}")]
    constraints = learned[0].constraints or Constraints()
    t_cal = time.perf_counter() - t0
    priors_cal = tune_priors(rq, constraints, split)
    print(f"priors calibration: {priors_cal.describe()} (train mean d_F@1 {priors_cal.mean_d_frechet_m:.2f} m, "
          f"1 - P: {priors_cal.identity_d_frechet_m:.2f} m)")
    learned += [PriorsRow("priors", IDENTITY), PriorsRow("priors_cal", priors_cal)]
    config = RunConfig(settings=PlannerSettings(k=4), constraints=constraints, figures=False, progress=False)
    out = rq / f"calibration_benchmark_{split}"
    if out.exists():
        shutil.rmtree(out)
    res = run_benchmark(scene_split(rq / "unseen/scenes", "test", split_file=rq / "unseen_split.json"), out,
                        builtins=("geometric",), learned=learned, tune_dirs=scene_split(
                            rq / "train/scenes", "train", split_file=rq / "train_split.json"),
                        oracles=[parse_costmap_spec(f"truth={rq}/unseen/raw/truth/{{scene}}_cost.tif")], config=config)
    t_all = time.perf_counter() - t0
    per: dict = {}
    for r in res.rows:
        if r.status == "ok":
            per.setdefault((r.scene, r.trajectory_id), {})[r.method] = (r.d_frechet_1_m, r.d_frechet_m)
    methods = [m["method"] for m in json.loads((out / "table.json").read_text())["methods"]]
    common = [q for q, v in per.items() if set(v) == set(methods)]
    table = {r["method"]: r for r in csv.DictReader(open(out / "table.csv"))}
    rho: dict = {}
    for r in csv.DictReader(open(out / "oracle_agreement.csv")):
        rho.setdefault(r["method"], []).append(float(r["spearman"]))
    print(f"{len(common)} of {len(per)} queries planned by every row; calibrate {t_cal:.0f} s, all {t_all:.0f} s")
    print("| row | d_F@1 (m) | d_F@K (m) | gap closed @1 | @K | Spearman | calibration (gamma, length weight) |")
    print("|---|---|---|---|---|---|---|")
    cals = res.calibrations
    for m in methods:
        a = np.array([per[q][m] for q in common])
        c = cals.get(m, {})
        cal = f"{c.get('gamma', 1.0):g}, {c['length_weight_planned']:g}" if m in cals else "-"
        gap = [table[m].get(k) or "nan" for k in ("gap_closed_1", "gap_closed")]
        rho_m = f"{np.mean(rho[m]):.3f}" if rho.get(m) and np.isfinite(rho[m]).all() else "-"
        print(f"| {m} | {a[:, 0].mean():.2f} | {a[:, 1].mean():.2f} | {float(gap[0]):.2f} | {float(gap[1]):.2f} | "
              f"{rho_m} | {cal} |")
    for base in [f"s{s}" for s in seeds] + ["priors"]:
        other = f"cal_{base}" if base != "priors" else "priors_cal"
        a, b = (np.array([per[q][m] for q in common]) for m in (other, base))
        p = [paired_wilcoxon(a[:, j], b[:, j]) for j in (0, 1)]
        print(f"{other} - {base}: d_F@1 {(a[:, 0] - b[:, 0]).mean():+.2f} m (Wilcoxon p {p[0]:.2g}), "
              f"d_F@K {(a[:, 1] - b[:, 1]).mean():+.2f} m (p {p[1]:.2g})")


if __name__ == "__main__":
    main(Path(sys.argv[1]), sys.argv[2:] or ["0", "1", "2"], os.environ.get("CAL_SPLIT", "train"))
