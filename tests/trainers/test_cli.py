"""CLI smoke tests: fit / validate / test / predict through ``main([...])`` on tiny scenes."""

from __future__ import annotations

import csv
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import rasterio
import torch

from lightning_trav.data.scene import read_meta
from tests.trainers.conftest import CONFIGS, SMALL, overlay, run_main


# A and E differ most from the default (no anchors; single head); B, C, D only in loss weights.
@pytest.mark.parametrize("config", [
    "default", "ablation_A", "ablation_E",
    *(pytest.param(c, marks=pytest.mark.slow) for c in ("ablation_B", "ablation_C", "ablation_D")),
])
def test_fast_dev_run_every_config(config: str, prepared_scenes: Path, tmp_path: Path, capsys) -> None:
    configs = ["--config", CONFIGS / "default.yaml"]
    if config != "default":  # the ablations are overlays on default.yaml
        configs += ["--config", CONFIGS / f"{config}.yaml"]
    rc, _, err = run_main(capsys, [
        "fit", *configs, "--config", overlay(tmp_path), *SMALL,
        "--data.init_args.scenes_root", prepared_scenes, "--trainer.fast_dev_run", "1",
    ])
    assert rc == 0, err


def test_print_config(prepared_scenes: Path, capsys) -> None:
    from lightning_trav.models.options import NetworkOptions

    rc, out, _ = run_main(capsys, ["fit", "--config", CONFIGS / "default.yaml", "--print_config"])
    assert rc == 0
    assert "scenes_root: data/synth_default/scenes" in out and "image_encoder: small_cnn" in out
    assert "lightning_trav.module.TravTask" in out
    network = out.split("    network:\n", 1)[1].split("\n    loss:", 1)[0]
    shown = {line.split(":", 1)[0].strip() for line in network.splitlines()}
    assert shown == set(NetworkOptions().as_kwargs())  # every network key, not only the config's
    assert "decoder: unet" in network


@pytest.mark.parametrize("args,needle", [
    (["--model.init_args.network.fusion_strid", "2"], "fusion_strid"),
    (["--model.init_args.network.decoder", "unte"], "Expected a typing.Literal['bilinear', 'unet']. Got value: unte"),
])
def test_bad_network_option_is_refused(args: list[str], needle: str, capsys) -> None:
    rc, _, err = run_main(capsys, ["fit", "--config", CONFIGS / "default.yaml", *args, "--print_config"])
    assert rc == 2 and needle in err


def test_fit_logs_every_term_and_ramps_alpha_per_step(trained: dict) -> None:
    rows = list(csv.DictReader(trained["metrics"].open()))
    cols = set(rows[0])
    for term in ("path", "mass", "tv", "track", "traj", "intensity", "slope", "height"):
        assert f"train_loss_{term}" in cols and f"val_loss_{term}" in cols
    assert {"train_loss", "val_loss", "alpha_aux"} <= cols
    assert not any("/" in c for c in cols)
    alpha = [float(r["alpha_aux"]) for r in rows if r.get("alpha_aux")]
    # 4 steps in epoch 0 of a 3-epoch ramp: alpha = step / 4 / 3, rising every step
    assert alpha == pytest.approx([i / 4 / 3 for i in range(4)])
    val = [float(r["val_loss"]) for r in rows if r.get("val_loss")]
    assert len(val) == 1 and math.isfinite(val[0])
    assert trained["ckpt"].exists()


def test_checkpoint_loads_weights_only(trained: dict) -> None:
    from lightning_trav.models.network import network_from_checkpoint
    from lightning_trav.module import TravTask

    ckpt = torch.load(trained["ckpt"], map_location="cpu", weights_only=True)
    assert ckpt["hyper_parameters"]["network"]["image_encoder"] == "small_cnn"
    pi = float(ckpt["state_dict"]["class_prior"])
    assert 0.0 < pi < 1.0
    task = TravTask.load_from_checkpoint(trained["ckpt"], map_location="cpu", weights_only=True).eval()
    assert task.loss.prior == pytest.approx(pi)
    net, _ = network_from_checkpoint(trained["ckpt"])
    x, lid = torch.rand(1, 3, 64, 64), torch.rand(1, 8, 32, 32)
    with torch.no_grad():
        assert torch.equal(task.net(x, lid)["traversability"], net(x, lid)["traversability"])


def test_resume_advances_the_epoch(trained: dict, prepared_scenes: Path, tmp_path: Path, capsys) -> None:
    before = torch.load(trained["ckpt"], map_location="cpu", weights_only=True)
    rc, _, err = run_main(capsys, [
        "fit", "--config", CONFIGS / "default.yaml", "--config", overlay(tmp_path), *SMALL,
        "--data.init_args.scenes_root", prepared_scenes, "--trainer.max_epochs", "2",
        "--ckpt_path", trained["ckpt"],
    ])
    assert rc == 0, err
    after = torch.load(tmp_path / "ckpt" / "last.ckpt", map_location="cpu", weights_only=True)
    assert after["epoch"] == before["epoch"] + 1
    assert after["global_step"] == 2 * before["global_step"]
    assert float(after["state_dict"]["class_prior"]) == float(before["state_dict"]["class_prior"])


@pytest.mark.parametrize("sub", ["validate", "test"])
def test_validate_and_test(sub: str, trained: dict, prepared_scenes: Path, tmp_path: Path, capsys) -> None:
    rc, out, err = run_main(capsys, [
        sub, "--config", CONFIGS / "default.yaml", "--config", overlay(tmp_path), *SMALL,
        "--data.init_args.scenes_root", prepared_scenes, "--ckpt_path", trained["ckpt"],
    ])
    assert rc == 0, err
    assert ("val_loss" if sub == "validate" else "test_loss") in out


def test_predict_writes_geotiffs_and_pngs(trained: dict, prepared_scenes: Path, tmp_path: Path, capsys) -> None:
    rc, _, err = run_main(capsys, [
        "predict", "--config", CONFIGS / "default.yaml", "--config", overlay(tmp_path), *SMALL,
        "--data.init_args.scenes_root", prepared_scenes, "--data.init_args.predict_split", "all",
        "--model.init_args.predict_tile", "32", "--model.init_args.predict_overlap", "8",
        "--ckpt_path", trained["ckpt"],
    ])
    assert rc == 0, err
    scenes = sorted(p.name for p in prepared_scenes.iterdir() if p.is_dir())
    assert sorted(p.name for p in (tmp_path / "pred").iterdir()) == scenes
    for sid in scenes:
        d = tmp_path / "pred" / sid
        grid = read_meta(prepared_scenes / sid).scene_grid
        with rasterio.open(d / "traversability.tif") as t, rasterio.open(d / "cost.tif") as c:
            assert t.crs == grid.crs and c.crs == grid.crs
            assert t.transform.almost_equals(grid.transform) and t.shape == grid.shape
            tv, cv = t.read(1), c.read(1)
        assert np.all((tv >= 0) & (tv <= 1)) and np.allclose(cv, 1 - tv, atol=1e-6)
        assert tv.std() > 0  # a map, not a constant
        for png in ("traversability.png", "cost.png"):
            assert (d / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_wandb_logs_offline_without_account(prepared_scenes: Path, tmp_path: Path, capsys, monkeypatch) -> None:
    monkeypatch.delenv("WANDB_API_KEY", raising=False)
    monkeypatch.setenv("WANDB_MODE", "offline")
    rc, _, err = run_main(capsys, [
        "fit", "--config", CONFIGS / "default.yaml", "--config", overlay(tmp_path, logger="wandb"), *SMALL,
        "--data.init_args.scenes_root", prepared_scenes, "--trainer.max_steps", "1",
        "--trainer.limit_val_batches", "1",
    ])
    assert rc == 0, err
    runs = list((tmp_path / "logs" / "wandb").glob("offline-run-*"))
    assert len(runs) == 1 and any(runs[0].glob("*.wandb"))


# -- bad input: one clear line on stderr, exit code 2 -------------------------------------------

def _copy_scenes(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


def test_scene_missing_a_raster(prepared_scenes: Path, tmp_path: Path, capsys) -> None:
    root = _copy_scenes(prepared_scenes, tmp_path / "scenes")
    sid = min(p.name for p in root.iterdir() if p.is_dir())
    (root / sid / "osm_track.tif").unlink()
    rc, _, err = run_main(capsys, [
        "fit", "--config", CONFIGS / "default.yaml", "--config", overlay(tmp_path), *SMALL,
        "--data.init_args.scenes_root", root, "--trainer.fast_dev_run", "1",
    ])
    assert rc == 2
    assert "error:" in err and "osm_track" in err and "missing raster" in err


def test_scene_with_mismatched_shapes(prepared_scenes: Path, tmp_path: Path, capsys) -> None:
    from lightning_trav.geo.raster_io import write_geotiff

    root = _copy_scenes(prepared_scenes, tmp_path / "scenes")
    for sid in sorted(p.name for p in root.iterdir() if p.is_dir()):
        g = read_meta(root / sid).scene_grid
        short = g.window(0, 0, g.height - 1, g.width)
        write_geotiff(root / sid / "slope.tif", np.zeros((g.height - 1, g.width), np.float32), short)
    rc, _, err = run_main(capsys, [
        "fit", "--config", CONFIGS / "default.yaml", "--config", overlay(tmp_path), *SMALL,
        "--data.init_args.scenes_root", root, "--trainer.fast_dev_run", "1",
    ])
    assert rc == 2 and "slope.tif" in err and "does not match the scene grid" in err


def _edited_checkpoint(src: Path, dst: Path, **network) -> Path:
    """A copy of a checkpoint whose saved network config was changed (its weights were not)."""
    ckpt = torch.load(src, map_location="cpu", weights_only=True)
    ckpt["hyper_parameters"]["network"] = {**ckpt["hyper_parameters"]["network"], **network}
    torch.save(ckpt, dst)
    return dst


def test_checkpoint_from_incompatible_config(trained: dict, prepared_scenes: Path, tmp_path: Path, capsys) -> None:
    # LightningCLI rebuilds the model from the checkpoint's own hparams, so the mismatch that
    # reaches a user is weights that do not fit the network their config describes.
    ckpt = _edited_checkpoint(trained["ckpt"], tmp_path / "narrow.ckpt", feat_channels=32)
    rc, _, err = run_main(capsys, [
        "validate", "--config", CONFIGS / "default.yaml", "--config", overlay(tmp_path), *SMALL,
        "--data.init_args.scenes_root", prepared_scenes, "--ckpt_path", ckpt,
    ])
    assert rc == 2 and "narrow.ckpt" in err and "does not match the configured network" in err
    bad = _edited_checkpoint(trained["ckpt"], tmp_path / "alien.ckpt", n_wheels=4)
    rc, _, err = run_main(capsys, [
        "test", "--config", CONFIGS / "default.yaml", "--config", overlay(tmp_path), *SMALL,
        "--data.init_args.scenes_root", prepared_scenes, "--ckpt_path", bad,
    ])
    # the typed network options refuse the unknown key before LightningCLI rebuilds the model from it
    assert rc == 2 and "alien.ckpt" in err and "model.network" in err and "n_wheels" in err


def test_missing_scenes_root(tmp_path: Path, capsys) -> None:
    rc, _, err = run_main(capsys, [
        "fit", "--config", CONFIGS / "default.yaml", "--config", overlay(tmp_path), *SMALL,
        "--data.init_args.scenes_root", tmp_path / "nowhere", "--trainer.fast_dev_run", "1",
    ])
    assert rc == 2 and "nowhere" in err


def test_ddp_two_processes_on_cpu(prepared_scenes: Path, tmp_path: Path) -> None:
    """Fit with strategy=ddp, accelerator=cpu, devices=2 (a subprocess: DDP re-launches the script)."""
    import os
    import subprocess
    import sys

    from tests.trainers.conftest import ROOT

    env = {**os.environ, "PYTHONPATH": str(ROOT), "WANDB_MODE": "offline"}
    cmd = [
        sys.executable, "-m", "lightning_trav", "fit", "--config", str(CONFIGS / "default.yaml"),
        "--config", str(overlay(tmp_path)), *SMALL, "--data.init_args.scenes_root", str(prepared_scenes),
        "--trainer.strategy", "ddp", "--trainer.devices", "2", "--trainer.max_steps", "2",
        "--trainer.limit_val_batches", "1",
    ]
    proc = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "world_size: 2" in (proc.stdout + proc.stderr) or "MEMBER: 2/2" in (proc.stdout + proc.stderr)
    ckpt = torch.load(tmp_path / "ckpt" / "last.ckpt", map_location="cpu", weights_only=True)
    assert ckpt["global_step"] == 2
