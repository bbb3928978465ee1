"""TravDataset: aligned crops, identical augmentation of every raster, deterministic evaluation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from lightning_trav import InputError
from lightning_trav.data.training.dataset import (
    RandomIndexSampler,
    SceneDataset,
    TravDataset,
    apply_transform,
)
from lightning_trav.data.training.splits import scene_split
from lightning_trav.data.training.windows import take_window
from tests.helpers.scenes import make_prepared_scene

TRACK_RGB = np.array([170, 150, 120]) / 255.0  # colour the helper paints on OSM tracks
RASTERS = ("lidar", "start", "goal", "traj_mask", "traj_agg")


@pytest.fixture(scope="module")
def dirs(prepared_scenes: Path) -> list[Path]:
    return scene_split(prepared_scenes, "all")


def test_sample_shapes_and_labels(dirs: list[Path]) -> None:
    ds = TravDataset(dirs, crop=32, image_scale=4)
    x = ds[123]
    assert x["image"].shape == (3, 128, 128) and x["image"].dtype == torch.float32
    assert x["lidar"].shape == (8, 32, 32)
    for k in ("start", "goal", "traj_mask", "traj_agg"):
        assert x[k].shape == (1, 32, 32)
    m = x["traj_mask"][0]
    assert m.sum() >= 2
    # start/goal peaks sit on trajectory cells; the single trajectory is part of the aggregate
    for k in ("start", "goal"):
        r, c = np.unravel_index(int(torch.argmax(x[k][0])), (32, 32))
        assert float(x[k][0, r, c]) == pytest.approx(1.0) and m[r, c] == 1
    assert torch.all(x["traj_agg"][0][m > 0] == 1)
    assert x["image"].min() >= 0 and x["image"].max() <= 1
    assert torch.isfinite(x["lidar"]).all()


def test_training_samples_are_seeded_per_index(dirs: list[Path]) -> None:
    ds = TravDataset(dirs, crop=32, seed=1)
    a, b, c = ds[7], ds[7], ds[8]
    assert all(torch.equal(a[k], b[k]) for k in RASTERS)
    assert not all(torch.equal(a[k], c[k]) for k in RASTERS)


@pytest.mark.parametrize("t", range(1, 8))
def test_transform_applies_identically_to_every_raster(dirs: list[Path], t: int) -> None:
    ds = TravDataset(dirs, crop=32, image_scale=2)
    base = ds.make_sample(0, 0, 10, 4, 4, 0)
    moved = ds.make_sample(0, 0, 10, 4, 4, t)
    for k in RASTERS:
        assert torch.equal(moved[k], torch.from_numpy(apply_transform(base[k].numpy(), t))), k
    assert torch.allclose(moved["image"], torch.from_numpy(apply_transform(base["image"].numpy(), t)), atol=1e-6)
    assert int(moved["transform"]) == t


@pytest.mark.parametrize("image_scale", [1, 2, 4])
def test_imagery_stays_aligned_with_lidar(dirs: list[Path], image_scale: int) -> None:
    """On OSM-track cells the imagery shows the track colour, after any augmentation."""
    ds = TravDataset(dirs, crop=32, image_scale=image_scale)
    for i in range(12):
        x = ds[1000 + i]
        s = image_scale
        cell_rgb = x["image"].reshape(3, 32, s, 32, s).mean(dim=(2, 4)).numpy()
        track = x["lidar"][4].numpy() > 0.5
        if track.sum() < 5:
            continue
        err = np.abs(cell_rgb[:, track] - TRACK_RGB[:, None]).mean()
        err_off = np.abs(cell_rgb[:, ~track] - TRACK_RGB[:, None]).mean()
        assert err < 0.06 < err_off


def test_eval_windows_are_fixed(dirs: list[Path]) -> None:
    a = TravDataset(dirs, crop=32, train=False, eval_samples_per_scene=3)
    b = TravDataset(dirs, crop=32, train=False, eval_samples_per_scene=3)
    assert a.items == b.items and len(a) == 3 * len(dirs)
    for i in range(len(a)):
        xa, xb = a[i], b[i]
        assert int(xa["transform"]) == 0
        assert all(torch.equal(xa[k], xb[k]) for k in RASTERS)


def test_window_stride_quantises_origins(dirs: list[Path]) -> None:
    ds = TravDataset(dirs, crop=32, window_stride=8)
    origins = {tuple(ds[i]["window"][:2].tolist()) for i in range(40)}
    assert all(r % 8 == 0 and c % 8 == 0 for r, c in origins)


def test_crop_larger_than_scene_is_zero_padded(dirs: list[Path]) -> None:
    ds = TravDataset(dirs[:1], crop=80, image_scale=2, augment=False)
    x = ds[0]
    assert x["lidar"].shape == (8, 80, 80) and x["image"].shape == (3, 160, 160)
    valid = x["lidar"][7]
    assert valid[:, 64:].sum() == 0 and valid[64:, :].sum() == 0  # padding is flagged invalid
    assert x["traj_mask"].sum() > 0


def test_take_window_pads() -> None:
    a = np.arange(16, dtype=np.float32).reshape(1, 4, 4)
    w = take_window(a, -1, 2, 3, 3)
    assert w.shape == (1, 3, 3)
    assert np.array_equal(w[0], [[0, 0, 0], [2, 3, 0], [6, 7, 0]])


def test_unlabeled_scenes_are_skipped(tmp_path: Path, dirs: list[Path]) -> None:
    unl = make_prepared_scene(tmp_path, "u00", 7, n_traj=0)
    ds = TravDataset([unl, dirs[0]], crop=32)
    assert [s.scene_id for s in ds.scenes] == [dirs[0].name]
    with pytest.raises(InputError, match="no labeled scene"):
        TravDataset([unl], crop=32)


def test_bad_scenes_raise_input_errors(tmp_path: Path) -> None:
    d = make_prepared_scene(tmp_path, "m00", 3)
    (d / "slope.tif").unlink()
    with pytest.raises(InputError, match="slope"):
        TravDataset([d], crop=32)
    d2 = make_prepared_scene(tmp_path, "m01", 4)
    from lightning_trav.data.scene import read_meta
    from lightning_trav.geo.raster_io import write_geotiff

    g = read_meta(d2).scene_grid
    write_geotiff(d2 / "height.tif", np.zeros((10, 10), np.float32), g.window(0, 0, 10, 10))
    with pytest.raises(InputError, match="does not match the scene grid"):
        TravDataset([d2], crop=32)


def test_random_index_sampler_epochs() -> None:
    s = RandomIndexSampler(16, seed=0)
    e0, e1 = list(s), list(s)
    assert len(e0) == len(s) == 16 and e0 != e1
    s.set_epoch(0)
    assert list(s) == e0  # resuming at an epoch redraws that epoch's samples


def test_scene_dataset_whole_scene(dirs: list[Path]) -> None:
    ds = SceneDataset(dirs[:2], image_scale=4)
    x = ds[1]
    assert x["lidar"].shape == (8, 64, 64) and x["image"].shape == (3, 256, 256)
    native = SceneDataset(dirs[:1])[0]["image"]
    assert native.dtype == torch.uint8 and native.shape == (3, 128, 128)


def test_scene_key_changes_when_a_scene_is_re_prepared(tmp_path: Path) -> None:
    d = make_prepared_scene(tmp_path, "r00", 1)
    k1 = TravDataset([d], crop=32)[0]["scene_key"]
    assert k1.startswith("r00@") and TravDataset([d], crop=32)[0]["scene_key"] == k1
    make_prepared_scene(tmp_path, "r00", 1, seed=5)  # same id, new content
    assert TravDataset([d], crop=32)[0]["scene_key"] != k1
