"""Selection by routes: val_dfrechet_m during fit, its fallbacks, T maps as images, the grid in the checkpoint."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import torch

from lightning_trav.route_validation import METRIC, score_routes, select_routes
from lightning_trav.runtime.constraints import Constraints
from tests.helpers.scenes import make_prepared_scene


def test_fit_logs_val_dfrechet_and_checkpoints_by_it(trained: dict) -> None:
    rows = list(csv.DictReader(trained["metrics"].open()))
    vals = [float(r[METRIC]) for r in rows if r.get(METRIC)]
    # one epoch: one value, a distance of a few cells on 64-cell scenes (not 0: T is barely trained)
    assert len(vals) == 1 and 0.0 < vals[0] < 64.0
    assert [float(r["val_routes_failed"]) for r in rows if r.get("val_routes_failed")] == [0.0]
    best = [p.name for p in (trained["dir"] / "ckpt").glob("epoch=*.ckpt")]
    assert best == [f"epoch=0-{METRIC}={vals[0]:.2f}.ckpt"]


def test_fit_writes_t_maps_as_pngs_for_the_csv_logger(trained: dict) -> None:
    pngs = sorted((trained["metrics"].parent / "maps").glob("*.png"))
    assert [p.name.split("_")[0] for p in pngs] == ["epoch=000"] * len(pngs) and 1 <= len(pngs) <= 2
    from matplotlib.image import imread

    img = imread(pngs[0])
    assert img.shape[:2] == (64, 64) and img[..., :3].std() > 0


def test_checkpoint_records_the_grid_and_the_constraints(trained: dict, prepared_scenes: Path) -> None:
    ckpt = torch.load(trained["ckpt"], map_location="cpu", weights_only=True)
    # tests.helpers scenes: 1 m cells, imagery x2; the default network sees imagery at x2
    assert ckpt["grid"] == {"g_res": 1.0, "g_res_range": [1.0, 1.0], "img_res": 0.5, "image_scale": 2}
    assert Constraints.from_dict(ckpt["hyper_parameters"]["constraints"]) == Constraints()


def _scenes(root: Path, n_traj: list[int], res: list[float] | None = None) -> list[Path]:
    res = res or [1.0] * len(n_traj)
    return [make_prepared_scene(root, f"s{i:02d}", i, size=48, n_traj=n, res=r)
            for i, (n, r) in enumerate(zip(n_traj, res))]


def test_route_selection_is_capped_spread_and_fixed(tmp_path: Path) -> None:
    dirs = _scenes(tmp_path, [3, 0, 3])
    all_routes = select_routes(dirs, 100)
    assert len(all_routes) == 6 and {q.scene_dir.name for q in all_routes} == {"s00", "s02"}
    picked = select_routes(list(reversed(dirs)), 3)
    assert [q.trajectory["id"] for q in picked] == ["s00_t0", "s00_t2", "s02_t2"]  # picks 0, 2, 5 of 6
    assert select_routes(dirs, 0) == []


def test_score_routes_plans_on_the_constrained_cost(tmp_path: Path) -> None:
    dirs = _scenes(tmp_path, [2])
    routes = select_routes(dirs, 4)
    free = score_routes(lambda s: np.ones(s.grid.shape, np.float32), routes, Constraints(), map_dirs=dirs)
    assert len(free.d_frechet_m) == 2 and free.failed == 0 and list(free.maps) == ["s00"]
    # a uniform T plans near-straight routes; a T that is high only under the drive follows it
    from lightning_trav.data.scene import load_scene

    scene = load_scene(dirs[0])
    follow = (scene.rasters["traj_count"] > 0).astype(np.float32) * 0.99 + 0.005
    along = score_routes(lambda s: follow, routes, Constraints())
    assert along.mean < free.mean
    # every cell evidence-lethal (no LiDAR anywhere, policy lethal): nothing can be planned
    def none_valid(s):
        s.rasters["valid"][:] = 0
        return np.ones(s.grid.shape, np.float32)

    blocked = score_routes(none_valid, routes, Constraints(no_lidar="lethal"))
    assert blocked.failed == 2 and math.isnan(blocked.mean)


def test_training_grid_records_the_median_and_range_of_cell_sizes(tmp_path: Path) -> None:
    from lightning_trav.checkpoint_extras import training_grid

    dirs = _scenes(tmp_path, [1, 1, 1], res=[1.0, 1.0, 0.5])
    assert training_grid(dirs[:2], 2) == {"g_res": 1.0, "g_res_range": [1.0, 1.0], "img_res": 0.5, "image_scale": 2}
    assert training_grid(dirs, 2) == {"g_res": 1.0, "g_res_range": [0.5, 1.0], "img_res": 0.5, "image_scale": 2}


def test_no_route_anywhere_falls_back_to_val_loss(prepared_scenes: Path, tmp_path: Path, capsys) -> None:
    """Drives that loop back are no planning query: nothing to score, the checkpoint monitors val_loss."""
    import shutil

    from tests.trainers.conftest import CONFIGS, SMALL, overlay, run_main

    root = tmp_path / "scenes"
    shutil.copytree(prepared_scenes, root)
    for f in root.glob("*/trajectories.geojson"):
        doc = json.loads(f.read_text())
        for feat in doc["features"]:
            xy = feat["geometry"]["coordinates"]
            feat["geometry"]["coordinates"] = xy + xy[::-1][1:]  # out and back: directness 0
        f.write_text(json.dumps(doc))
    rc, _, err = run_main(capsys, [
        "fit", "--config", CONFIGS / "default.yaml", "--config", overlay(tmp_path), *SMALL,
        "--data.init_args.scenes_root", root, "--trainer.max_epochs", "1",
        "--trainer.limit_train_batches", "0.25", "--trainer.limit_val_batches", "1",
        "--model.init_args.val_maps", "0",
    ])
    assert rc == 0, err
    assert [p.name.split("-")[1].split("=")[0] for p in (tmp_path / "ckpt").glob("epoch=*.ckpt")] == ["val_loss"]
    cols = next(csv.reader((tmp_path / "logs" / "csv" / "version_0" / "metrics.csv").open()))
    assert METRIC not in cols and "val_loss" in cols


def test_t_maps_reach_every_logger(tmp_path: Path, monkeypatch) -> None:
    import wandb
    from lightning.pytorch.loggers import CSVLogger, TensorBoardLogger, WandbLogger

    from lightning_trav.map_logging import log_maps

    monkeypatch.setenv("WANDB_MODE", "offline")
    if wandb.run is not None:  # an earlier fit's run (Lightning leaves it open): the logger would reuse it
        wandb.finish()
    t = np.linspace(0, 1, 48 * 40, dtype=np.float32).reshape(48, 40)
    csv_lg = CSVLogger(tmp_path / "csv", name="run", version=0)
    tb = TensorBoardLogger(tmp_path / "tb", name="run", version=0)
    wb = WandbLogger(save_dir=str(tmp_path / "wb"), project="lightning_trav_test", offline=True)
    written = log_maps([csv_lg, tb, wb], {"a": t, "b": 1 - t}, epoch=3, step=12)
    tb.experiment.flush()
    run_dir = Path(wb.experiment.dir)
    wb.experiment.finish()
    assert [p.name for p in written] == ["epoch=003_a.png", "epoch=003_b.png"]
    from matplotlib.image import imread

    img = imread(written[0])
    assert img.shape[:2] == (48, 40) and not np.allclose(img[0, 0], img[-1, -1])  # low T dark, high T bright
    assert any(p.stat().st_size > 1000 for p in (tmp_path / "tb" / "run" / "version_0").glob("events.*"))
    assert run_dir.is_relative_to(tmp_path / "wb")
    assert len(list(run_dir.rglob("media/images/val_traversability_*.png"))) == 2
