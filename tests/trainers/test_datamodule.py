"""TravDataModule: scene-level splits per stage, pinned split files, the corridor prior."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import pytest

from lightning_trav import InputError
from lightning_trav.data.training.datamodule import TravDataModule


def test_stages_use_disjoint_scenes(prepared_scenes: Path) -> None:
    dm = TravDataModule(str(prepared_scenes), crop=32, batch_size=2, samples_per_epoch=6, prior_samples=8)
    dm.setup("fit")
    dm.setup("test")
    train = {s.scene_id for s in dm.train_ds.scenes}
    val = {s.scene_id for s in dm.val_ds.scenes}
    test = {s.scene_id for s in dm.test_ds.scenes}
    assert train and val and test and not (train & val) and not (train & test) and not (val & test)
    batch = next(iter(dm.train_dataloader()))
    assert batch["lidar"].shape == (2, 8, 32, 32) and len(batch["scene"]) == 2
    assert len(dm.train_dataloader()) == 3
    assert [b["window"].tolist() for b in dm.val_dataloader()] == [b["window"].tolist() for b in dm.val_dataloader()]


def test_class_prior(prepared_scenes: Path) -> None:
    dm = TravDataModule(str(prepared_scenes), crop=32, prior_samples=16)
    single, agg = dm.class_prior("traj_mask", 5), dm.class_prior("traj_agg", 5)
    assert 0.0 < single <= agg < 1.0  # every trajectory covers at least one trajectory's corridor
    assert dm.class_prior("traj_mask", 5) == single  # cached, and fixed-seed
    assert TravDataModule(str(prepared_scenes), crop=32, prior_samples=16).class_prior("traj_mask", 5) == single
    assert dm.class_prior("traj_mask", 2) < single


def test_split_file_pins_datamodule(prepared_scenes: Path, tmp_path: Path) -> None:
    f = tmp_path / "split.json"
    f.write_text(json.dumps({"train": ["s00", "s01", "s02"], "val": ["s03"], "test": []}))
    dm = TravDataModule(str(prepared_scenes), crop=32, split_file=str(f), seed=123)
    dm.setup("fit")
    assert [s.scene_id for s in dm.train_ds.scenes] == ["s00", "s01", "s02"]
    assert [s.scene_id for s in dm.val_ds.scenes] == ["s03"]
    with pytest.raises(InputError, match="'test' split holds no scenes"):
        dm.setup("test")


def test_image_scale_and_stride_follow_the_model(prepared_scenes: Path) -> None:
    """Imagery is resampled to the attached network's image_scale (not the scenes' img_factor)."""
    dm = TravDataModule(str(prepared_scenes), crop=32, prior_samples=4)
    net = SimpleNamespace(image_scale=3, image_encoder_frozen=True)
    dm.trainer = SimpleNamespace(lightning_module=SimpleNamespace(net=net))
    dm.setup("fit")
    x = dm.train_ds[5]
    assert x["image"].shape == (3, 96, 96) and dm.train_ds.window_stride == 4
    dm.setup("predict")
    assert dm.predict_ds[0]["image"].shape == (3, 192, 192)
