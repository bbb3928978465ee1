"""What fit leaves its user: the split and the selected checkpoint printed, best.txt, learning curves."""

from __future__ import annotations

import contextlib
import csv
import io
import math
from pathlib import Path

import pytest
import torch

from lightning_trav.data.training.splits import split_ids
from lightning_trav.main import main
from tests.trainers.conftest import CONFIGS, SMALL, overlay, run_main


@pytest.fixture(scope="module")
def wandb_fit(prepared_scenes: Path, tmp_path_factory: pytest.TempPathFactory) -> dict:
    """A 2-epoch fit with the default logger (wandb, offline): its folder, exit code and stderr."""
    tmp = tmp_path_factory.mktemp("fit_report")
    mp = pytest.MonkeyPatch()
    mp.delenv("WANDB_API_KEY", raising=False)
    mp.setenv("WANDB_MODE", "offline")
    err = io.StringIO()  # module scope: no capsys; the summary lines go to sys.stderr
    with contextlib.redirect_stderr(err):
        rc = main([str(a) for a in [
            "fit", "--config", CONFIGS / "default.yaml", "--config", overlay(tmp, logger="wandb"), *SMALL,
            "--data.init_args.scenes_root", prepared_scenes, "--trainer.max_epochs", "2",
            "--model.init_args.val_maps", "0",
        ]])
    mp.undo()
    return {"dir": tmp, "rc": rc, "err": err.getvalue()}


def test_fit_prints_the_split(wandb_fit: dict, prepared_scenes: Path) -> None:
    assert wandb_fit["rc"] == 0, wandb_fit["err"][-3000:]
    splits = split_ids(prepared_scenes)
    err = wandb_fit["err"]
    counts = ", ".join(f"{k} {len(v)}" for k, v in splits.items())
    assert f"split of {prepared_scenes}: {counts} scenes" in err
    for name, ids in splits.items():
        line = next(ln for ln in err.splitlines() if ln.strip().startswith(f"{name}:"))
        assert all(s in line for s in ids), line


def test_fit_records_and_prints_the_selected_checkpoint(wandb_fit: dict) -> None:
    ckpt_dir = wandb_fit["dir"] / "ckpt"
    best = (ckpt_dir / "best.txt").read_text().strip()
    assert best != "last.ckpt" and best.startswith("epoch=") and (ckpt_dir / best).is_file()
    saved = torch.load(ckpt_dir / "last.ckpt", map_location="cpu", weights_only=True)
    state = next(v for k, v in saved["callbacks"].items() if k.startswith("ModelCheckpoint"))
    assert Path(state["best_model_path"]).name == best  # the selection Lightning made, not another one
    score = float(state["best_model_score"])
    assert f"selected checkpoint: {ckpt_dir / best} (val_dfrechet_m {score:.4g}, min" in wandb_fit["err"]


def test_fit_writes_learning_curves_whatever_the_logger(wandb_fit: dict) -> None:
    ckpt_dir = wandb_fit["dir"] / "ckpt"
    rows = list(csv.DictReader((ckpt_dir / "learning_curves.csv").open()))
    assert [int(r["epoch"]) for r in rows] == [-1, 0, 1]  # -1: the validation at initialisation
    trained = rows[1:]
    for term in ("path", "mass", "tv", "track", "traj", "intensity", "slope", "height"):
        assert all(r[f"train_loss_{term}"] and r[f"val_loss_{term}"] for r in trained), term
        assert rows[0][f"val_loss_{term}"] and not rows[0][f"train_loss_{term}"], term  # no step trained yet
    for col in ("train_loss", "val_loss", "val_dfrechet_m"):
        assert all(math.isfinite(float(r[col])) for r in trained), col
    saved = torch.load(ckpt_dir / "last.ckpt", map_location="cpu", weights_only=True)
    state = next(v for k, v in saved["callbacks"].items() if k.startswith("ModelCheckpoint"))
    # selection is over the trained epochs: the row at initialisation is never a checkpoint
    best = min(float(r["val_dfrechet_m"]) for r in trained)
    assert best == pytest.approx(float(state["best_model_score"]), rel=1e-5)
    assert (ckpt_dir / "learning_curves.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(ckpt_dir.glob(".learning_curves*"))  # no temp file left behind


def test_learning_curves_keep_earlier_rows_on_resume(wandb_fit: dict, prepared_scenes: Path, tmp_path: Path,
                                                     capsys) -> None:
    from lightning_trav.learning_curves import read_rows, write_csv

    ckpt_dir = tmp_path / "ckpt"
    first = read_rows(wandb_fit["dir"] / "ckpt" / "learning_curves.csv")
    write_csv(ckpt_dir / "learning_curves.csv", first + [{"epoch": 9.0, "step": 1e9, "val_loss": 1.0}])
    rc, _, err = run_main(capsys, [
        "fit", "--config", CONFIGS / "default.yaml", "--config", overlay(tmp_path), *SMALL,
        "--data.init_args.scenes_root", prepared_scenes, "--trainer.max_epochs", "3",
        "--model.init_args.val_maps", "0", "--ckpt_path", wandb_fit["dir"] / "ckpt" / "last.ckpt",
    ])
    assert rc == 0, err
    rows = read_rows(ckpt_dir / "learning_curves.csv")
    # the row at initialisation and the two earlier epochs kept (no second init row), the stale row dropped
    assert [int(r["epoch"]) for r in rows] == [-1, 0, 1, 2]
    assert [r["val_loss"] for r in rows[:3]] == pytest.approx([r["val_loss"] for r in first])
