"""configs/ground.yaml: the ground rasters as LiDAR channels, from fit through the checkpoint and export to onboard."""

from __future__ import annotations

from pathlib import Path

import torch
import yaml

from lightning_trav.data.channels import GROUND_RASTERS, LIDAR_CHANNELS
from lightning_trav.data.scene import read_meta
from tests.helpers.scenes import make_prepared_scenes
from tests.trainers.conftest import CONFIGS, SMALL, overlay, run_main

GROUND_NET = [*LIDAR_CHANNELS, *GROUND_RASTERS]
GROUND = ["--config", CONFIGS / "default.yaml", "--config", CONFIGS / "ground.yaml"]


def test_ground_overlay_adds_only_the_channels(capsys) -> None:
    doc = yaml.safe_load((CONFIGS / "ground.yaml").read_text())
    assert doc["model"] == {"init_args": {"network": {"lidar_channels": GROUND_NET}}}
    rc, out, err = run_main(capsys, ["fit", *GROUND, "--print_config"])
    assert rc == 0, err
    net = yaml.safe_load(out)["model"]["init_args"]["network"]
    assert net["lidar_channels"] == GROUND_NET and net["decoder"] == "unet"  # the rest from default.yaml


def test_ground_channels_round_trip_through_checkpoint_export_and_onboard(
    prepared_scenes: Path, tmp_path: Path, capsys
) -> None:
    from lightning_trav_deploy.onboard import cli as onboard
    from lightning_trav_export.__main__ import cli as export

    from lightning_trav.runtime.session import ModelSession

    scenes = tmp_path / "scenes"
    make_prepared_scenes(scenes, n_scenes=3, ground=True)
    rc, _, err = run_main(capsys, [
        "fit", *GROUND, "--config", overlay(tmp_path / "run"), *SMALL, "--data.init_args.scenes_root", scenes,
        "--trainer.max_epochs", "1", "--trainer.limit_train_batches", "2", "--trainer.limit_val_batches", "1",
        "--model.init_args.val_routes", "1", "--model.init_args.val_maps", "0",
    ])
    assert rc == 0, err
    ckpt = tmp_path / "run" / "ckpt" / "last.ckpt"
    hp = torch.load(ckpt, map_location="cpu", weights_only=True)["hyper_parameters"]
    assert hp["network"]["lidar_channels"] == GROUND_NET
    onnx = tmp_path / "model.onnx"
    assert export(["--ckpt", str(ckpt), "--out", str(onnx), "--tile", "32", "--g-res", "1.0"]) == 0
    assert ModelSession(onnx).meta.lidar_channels == GROUND_NET
    capsys.readouterr()

    def run(scene: Path, out: Path) -> int:
        x, y = read_meta(scene).scene_grid.cell_to_world(5, 58)
        return onboard(["--model", str(onnx), "--scene", str(scene), "--goal-utm", f"{float(x)!r},{float(y)!r}",
                        "--out", str(out), "--no-png", "--k", "1", "--tile", "32"])

    assert run(scenes / "s00", tmp_path / "ok") == 0
    old = prepared_scenes / "s00"  # prepared before the ground model
    assert run(old, tmp_path / "refused") == 2 and not (tmp_path / "refused").exists()
    assert capsys.readouterr().err.strip().splitlines()[-1].startswith(
        f"error: {old}: no dtm.tif, which the model's LiDAR channel 'dtm' needs")


def test_fit_with_ground_channels_refuses_old_scenes(prepared_scenes: Path, tmp_path: Path, capsys) -> None:
    rc, _, err = run_main(capsys, [
        "fit", *GROUND, "--config", overlay(tmp_path), *SMALL, "--data.init_args.scenes_root", prepared_scenes,
        "--trainer.fast_dev_run", "1",
    ])
    assert rc == 2
    assert "error:" in err and "no dtm.tif, which the model's LiDAR channel 'dtm' needs" in err
