"""configs/paper.yaml: instantiated with the DINOv3-SAT encoder swapped for a tiny one."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.trainers.conftest import CONFIGS, overlay, run_main
from tests.trainers.tiny_dino import tiny_paper_overrides, write_tiny_dinov3


@pytest.fixture(scope="module")
def tiny_weights(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_tiny_dinov3(tmp_path_factory.mktemp("dino") / "tiny_dinov3_sat.safetensors")


def test_paper_config_values(capsys) -> None:
    rc, out, _ = run_main(capsys, ["fit", "--config", CONFIGS / "paper.yaml", "--print_config"])
    assert rc == 0
    for needle in ("image_encoder: dinov3_vitl16_sat", "crop: 1024", "tile: 1024", "fusion_stride: 4",
                   "precision: bf16-mixed", "feature_cache: true", "image_scale: 1"):
        assert needle in out, needle


def test_paper_config_fits_with_a_tiny_encoder(
    tiny_weights: Path, prepared_scenes: Path, tmp_path: Path, capsys
) -> None:
    rc, _, err = run_main(capsys, [
        "fit", "--config", CONFIGS / "paper.yaml", "--config", overlay(tmp_path),
        *tiny_paper_overrides(tiny_weights, tmp_path),
        "--data.init_args.scenes_root", prepared_scenes, "--trainer.max_steps", "2",
        "--trainer.limit_val_batches", "1",
    ])
    assert rc == 0, err
    assert (tmp_path / "ckpt" / "last.ckpt").exists()
    assert any((tmp_path / "feature_cache").rglob("*.pt"))  # the frozen features were cached


def test_paper_config_missing_weights(prepared_scenes: Path, tmp_path: Path, capsys) -> None:
    missing = tmp_path / "no_such_dinov3.pth"
    rc, _, err = run_main(capsys, [
        "fit", "--config", CONFIGS / "paper.yaml", "--config", overlay(tmp_path),
        *tiny_paper_overrides(missing, tmp_path),
        "--data.init_args.scenes_root", prepared_scenes, "--trainer.fast_dev_run", "1",
    ])
    assert rc == 2
    errors = [line for line in err.splitlines() if line.startswith("error: ")]
    assert len(errors) == 1 and str(missing) in errors[0]
