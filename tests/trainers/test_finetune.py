"""Pretrain, then fine-tune: ``model.init_weights`` starts ``fit`` from a checkpoint's network weights only."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from lightning_trav import InputError
from lightning_trav.checkpoint_extras import grid_mismatch, load_init_weights
from tests.trainers.conftest import CONFIGS, SMALL, overlay, run_main

NET = {"image_encoder": "small_cnn", "image_scale": 2, "fusion_stride": 4}


def _task(**network):
    from lightning_trav.module import TravTask

    return TravTask(network={**NET, **network}, loss={"prior": 0.3}, val_routes=0)


def _checkpoint(task, path: Path, grid: dict | None = None) -> Path:
    """A TravTask checkpoint as Lightning writes it (hyper_parameters, state_dict, grid)."""
    ckpt = {"state_dict": task.state_dict(), "hyper_parameters": dict(task.hparams), "epoch": 7, "global_step": 70}
    if grid:
        ckpt["grid"] = grid
    torch.save(ckpt, path)
    return path


def test_init_weights_copies_the_network_strictly(tmp_path: Path) -> None:
    src = _task()
    with torch.no_grad():
        for p in src.net.parameters():
            p.add_(torch.randn_like(p))
    path = _checkpoint(src, tmp_path / "pre.ckpt", grid={"g_res": 1.0, "img_res": 0.5, "image_scale": 2})
    dst = _task()
    assert load_init_weights(dst.net, path) == {"g_res": 1.0, "img_res": 0.5, "image_scale": 2}
    for (k, a), b in zip(src.net.state_dict().items(), dst.net.state_dict().values()):
        assert torch.equal(a, b), k
    with pytest.raises(InputError, match=r"pre\.ckpt: model.init_weights does not fit the configured network"):
        load_init_weights(_task(feat_channels=32).net, path)
    with pytest.raises(InputError, match="nowhere.ckpt"):
        load_init_weights(dst.net, tmp_path / "nowhere.ckpt")
    assert grid_mismatch({"g_res": 1.0, "image_scale": 2}, {"g_res": 0.5, "image_scale": 2}) == "g_res 1.0 vs 0.5"
    assert grid_mismatch({"g_res": 1.0, "image_scale": 2}, {"g_res": 1.0, "image_scale": 2}) == ""


def test_finetune_config_starts_from_the_pretrained_weights(
    trained: dict, prepared_scenes: Path, tmp_path: Path, capsys
) -> None:
    # one step (a quarter of the 4 SMALL batches) at lr 0 leaves the parameters where init_weights put them
    rc, _, err = run_main(capsys, [
        "fit", "--config", CONFIGS / "default.yaml", "--config", CONFIGS / "finetune.yaml",
        "--config", overlay(tmp_path), *SMALL, "--data.init_args.scenes_root", prepared_scenes,
        "--model.init_args.init_weights", trained["ckpt"], "--model.init_args.lr", "0",
        "--trainer.max_epochs", "1", "--trainer.limit_train_batches", "0.25", "--trainer.limit_val_batches", "1",
        "--model.init_args.val_routes", "0", "--model.init_args.val_maps", "0",
    ])
    assert rc == 0, err
    pre = torch.load(trained["ckpt"], map_location="cpu", weights_only=True)
    tuned = torch.load(tmp_path / "ckpt" / "last.ckpt", map_location="cpu", weights_only=True)
    assert tuned["epoch"] == 0 and tuned["global_step"] == 1  # weights only: epoch and step start afresh
    assert tuned["hyper_parameters"]["init_weights"] == str(trained["ckpt"])
    net_cfg = pre["hyper_parameters"]["network"]  # default.yaml's network, whatever it is
    params = [f"net.{k}" for k, _ in _task(**net_cfg).net.named_parameters()]
    assert params and all(torch.equal(tuned["state_dict"][k], pre["state_dict"][k]) for k in params)
    untouched = _task(**net_cfg).state_dict()
    assert not all(torch.equal(tuned["state_dict"][k], untouched[k]) for k in params)


def test_pretrain_and_finetune_overlays_merge_onto_default(capsys) -> None:
    import yaml

    rc, out, err = run_main(capsys, ["fit", "--config", CONFIGS / "default.yaml", "--print_config"])
    assert rc == 0, err
    default = yaml.safe_load(out)["model"]["init_args"]
    for name, want in (("pretrain_synth", {"init_weights": None, "val_routes": 32}),
                       ("finetune", {"init_weights": "runs/pretrain_synth/checkpoints/last.ckpt", "lr": 0.0005})):
        rc, out, err = run_main(capsys, [
            "fit", "--config", CONFIGS / "default.yaml", "--config", CONFIGS / f"{name}.yaml", "--print_config",
        ])
        assert rc == 0, err
        cfg = yaml.safe_load(out)
        model = cfg["model"]["init_args"]
        assert {k: model[k] for k in want} == want, name
        assert model["network"] == default["network"] and model["loss"] == default["loss"], name
        assert cfg["trainer"]["default_root_dir"] == f"runs/{name}"
        assert cfg["trainer"]["callbacks"][0]["init_args"]["monitor"] == "val_dfrechet_m"
