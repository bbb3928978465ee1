"""Scenes read by window: only the crop's windows are read, and samples equal whole-scene reads."""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pytest
import rasterio.io
import torch
from rasterio.windows import Window
from torch.utils.data import DataLoader

from lightning_trav import InputError
from lightning_trav.data.channels import build_lidar_stack, rgb_to_float
from lightning_trav.data.scene import TRAJ_COUNT_FILE, Scene, load_scene
from lightning_trav.data.training.dataset import RandomIndexSampler, SceneDataset, TravDataset, apply_transform
from lightning_trav.data.training.splits import scene_split
from lightning_trav.data.training.windows import OPEN_RASTERS, OpenRasters, open_scene, read_window, take_window
from tests.helpers.scenes import make_prepared_scene

KEYS = ("image", "lidar", "start", "goal", "traj_mask", "traj_agg", "window", "transform")


@pytest.fixture(scope="module")
def tiled_scene(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 300 x 300 cell scene: its rasters are tiled (256 x 256 blocks), as a real scene's are."""
    return make_prepared_scene(tmp_path_factory.mktemp("tiled"), "t00", 0, size=300, img_factor=2)


@pytest.fixture()
def reads(monkeypatch: pytest.MonkeyPatch) -> list[tuple[str, Window | None]]:
    """Every pixel read through rasterio, as (file name, window)."""
    seen: list[tuple[str, Window | None]] = []
    original = rasterio.io.DatasetReader.read

    def spy(self: rasterio.io.DatasetReader, *args: object, **kwargs: object) -> np.ndarray:
        seen.append((Path(self.name).name, kwargs.get("window")))
        return original(self, *args, **kwargs)

    monkeypatch.setattr(rasterio.io.DatasetReader, "read", spy)
    return seen


def test_opening_many_scenes_reads_no_pixels(prepared_scenes: Path, tiled_scene: Path, reads: list) -> None:
    dirs = [*scene_split(prepared_scenes, "all"), tiled_scene]
    train = TravDataset(dirs, crop=32)
    TravDataset(dirs, crop=32, train=False, eval_samples_per_scene=4)
    assert reads == []
    assert len(train.scenes) == len(dirs) and all(not s.preloaded for s in train.scenes)


def test_a_crop_reads_only_its_windows(tiled_scene: Path, reads: list) -> None:
    ds = TravDataset([tiled_scene], crop=48, image_scale=2)
    for i in range(5):
        reads.clear()
        x = ds[i]
        r0, c0, h, w = x["window"].tolist()
        lidar_grid = {n for n, _ in reads if n != "rgb.tif"}
        assert len(lidar_grid) == 9 and len(reads) == 10  # 8 stack rasters + traj_count, the imagery once
        for name, win in reads:
            f = 2 if name == "rgb.tif" else 1
            assert win == Window(c0 * f, r0 * f, w * f, h * f), name


def test_a_window_past_the_edge_reads_only_the_overlap(tiled_scene: Path, reads: list) -> None:
    a = read_window(tiled_scene / "height.tif", 290, -4, 20, 10)
    assert reads == [("height.tif", Window(0, 290, 6, 10))]
    whole = load_scene(tiled_scene, with_rgb=False).rasters["height"][None]
    assert np.array_equal(a, take_window(whole, 290, -4, 20, 10), equal_nan=True)
    assert a.shape == (1, 20, 10) and np.all(a[:, 10:] == 0) and np.all(a[:, :, :4] == 0)


def _eager_sample_rasters(sc: Scene, r0: int, c0: int, n: int, t: int) -> dict[str, np.ndarray]:
    """The crop cut from whole-scene arrays, as training did before windowed reads."""
    f = sc.meta.img_factor
    lidar = build_lidar_stack(sc.rasters, sc.meta.height_offset)
    agg = (sc.rasters[TRAJ_COUNT_FILE] > 0).astype(np.float32)[None]
    rgb = rgb_to_float(take_window(sc.rgb, r0 * f, c0 * f, n * f, n * f))
    return {"lidar": apply_transform(take_window(lidar, r0, c0, n, n), t),
            "traj_agg": apply_transform(take_window(agg, r0, c0, n, n), t), "rgb": apply_transform(rgb, t)}


@pytest.mark.parametrize("crop", [48, 320])  # inside the scene, and larger than it (zero padding)
def test_windowed_samples_equal_whole_scene_samples(tiled_scene: Path, crop: int) -> None:
    lazy = TravDataset([tiled_scene], crop=crop, image_scale=2, seed=4)
    eager = TravDataset([tiled_scene], crop=crop, image_scale=2, seed=4, preload=True)
    assert eager.scenes[0].preloaded and not lazy.scenes[0].preloaded
    whole = load_scene(tiled_scene)
    for i in (0, 3, 11, 2**61 + 9):
        a, b = lazy[i], eager[i]
        for k in KEYS:
            assert a[k].dtype == b[k].dtype and torch.equal(a[k], b[k]), k
        r0, c0, n, _ = a["window"].tolist()
        ref = _eager_sample_rasters(whole, r0, c0, n, int(a["transform"]))
        assert np.array_equal(a["lidar"].numpy(), ref["lidar"])
        assert np.array_equal(a["traj_agg"].numpy(), ref["traj_agg"])
        assert torch.equal(a["image"], torch.from_numpy(ref["rgb"]))  # image_scale == img_factor: no resampling


def test_predict_reads_whole_scenes_as_before(prepared_scenes: Path) -> None:
    d = scene_split(prepared_scenes, "all")[0]
    x = SceneDataset([d])[0]
    sc = load_scene(d)
    assert torch.equal(x["image"], torch.from_numpy(sc.rgb))
    assert torch.equal(x["lidar"], torch.from_numpy(build_lidar_stack(sc.rasters, sc.meta.height_offset)))


def test_workers_open_their_own_files(prepared_scenes: Path) -> None:
    """A dataset used in the parent (files open there) gives the same batches from forked workers."""
    ds = TravDataset(scene_split(prepared_scenes, "all"), crop=32, samples_per_epoch=8)
    ds[0]
    assert len(OPEN_RASTERS) > 0
    assert len(pickle.dumps(ds)) < 200_000  # what a spawned worker receives: no pixels, no handles
    batches = {}
    for workers in (0, 2):
        loader = DataLoader(ds, batch_size=4, sampler=RandomIndexSampler(8, seed=2), num_workers=workers)
        batches[workers] = list(loader)
    for b0, b2 in zip(batches[0], batches[2], strict=True):
        assert all(torch.equal(b0[k], b2[k]) for k in ("image", "lidar", "traj_mask", "traj_agg"))


def test_open_files_are_bounded(prepared_scenes: Path) -> None:
    opened = OpenRasters(max_open=3)
    files = sorted(scene_split(prepared_scenes, "all")[0].glob("*.tif"))
    handles = [opened.get(p) for p in files]
    assert len(opened) == 3 and all(h.closed for h in handles[:-3]) and not any(h.closed for h in handles[-3:])
    assert opened.get(files[-1]) is handles[-1]  # a hit is served without reopening
    opened.close()
    assert len(opened) == 0 and all(h.closed for h in handles)


def test_damaged_scene_raises_input_error(tmp_path: Path) -> None:
    d = make_prepared_scene(tmp_path, "b00", 2)
    (d / "valid.tif").unlink()
    with pytest.raises(InputError, match="missing raster 'valid'"):
        open_scene(d)
    for name, size in (("slope.tif", 300), ("rgb.tif", 300), ("height.tif", 64)):  # tiled and striped
        d = make_prepared_scene(tmp_path / name, "b01", 3, size=size)
        f = d / name
        f.write_bytes(f.read_bytes()[: f.stat().st_size * 2 // 3])  # an interrupted copy
        with pytest.raises(InputError, match=f"{name}: unreadable GeoTIFF, truncated"):
            open_scene(d)  # found at setup, before any crop reads the lost blocks
