"""The frozen-encoder feature cache: keys, LRU bound, disk reuse, and exactness inside training."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from torch.utils.data import default_collate

from lightning_trav.data.training.dataset import TravDataset
from lightning_trav.data.training.feature_cache import FeatureCache, cache_key
from lightning_trav.data.training.splits import scene_split
from tests.trainers.tiny_dino import TINY_VIT, write_tiny_dinov3


def test_get_or_compute_encodes_only_missing() -> None:
    calls = []

    def encode(x: torch.Tensor) -> torch.Tensor:
        calls.append(len(x))
        return x * 2

    cache = FeatureCache()
    imgs = torch.arange(12, dtype=torch.float32).view(3, 4)
    keys = [cache_key("s", (0, i, 8, 8), 0, "enc", 1) for i in range(3)]
    a = cache.get_or_compute(keys[:2], imgs[:2], encode)
    b = cache.get_or_compute(keys, imgs, encode)
    assert calls == [2, 1] and cache.hits == 2 and cache.misses == 3
    assert torch.equal(a, imgs[:2] * 2) and torch.equal(b, imgs * 2)
    # another encoder, transform or window is another entry
    assert cache.get(cache_key("s", (0, 0, 8, 8), 0, "other", 1)) is None
    assert cache.get(cache_key("s", (0, 0, 8, 8), 3, "enc", 1)) is None


def test_lru_bound_and_disk(tmp_path: Path) -> None:
    x = torch.ones(256)  # 1 KiB
    cache = FeatureCache(max_bytes=3 * 1024, disk_dir=tmp_path)
    for i in range(5):
        cache.put(("k", i), x * i)
    assert len(cache) == 3 and cache.nbytes <= 3 * 1024
    assert cache._mem.get(("k", 0)) is None  # evicted from memory ...
    assert torch.equal(cache.get(("k", 0)), x * 0)  # ... but served from disk
    fresh = FeatureCache(disk_dir=tmp_path)  # a later run reuses the files
    assert torch.equal(fresh.get(("k", 4)), x * 4)
    half = FeatureCache(dtype=torch.float16)
    assert half.put("h", torch.rand(4)).dtype == torch.float16


@pytest.fixture(scope="module")
def frozen_task(tmp_path_factory: pytest.TempPathFactory):
    from lightning_trav.module import TravTask

    w = write_tiny_dinov3(tmp_path_factory.mktemp("dino") / "tiny.safetensors")
    net = {"image_encoder": "dinov3_vitl16_sat", "weights": str(w), "image_scale": 1, "tile": 32,
           "encoder_kwargs": {**TINY_VIT, "fpn_width": 16}}
    return TravTask(network=net, loss={"variant": "D", "prior": 0.2})


def test_cached_features_give_the_same_outputs(frozen_task, prepared_scenes: Path) -> None:
    task = frozen_task.eval()
    assert task.net.image_encoder_frozen and task.feature_cache is not None
    ds = TravDataset(scene_split(prepared_scenes, "all"), crop=32, image_scale=1, window_stride=8)
    batch = default_collate([ds[i] for i in range(3)])
    with torch.no_grad():
        plain = task(batch["image"], batch["lidar"], batch["start"], batch["goal"])
        first = task(batch["image"], batch["lidar"], batch["start"], batch["goal"], task._image_feats(batch))
        again = task(batch["image"], batch["lidar"], batch["start"], batch["goal"], task._image_feats(batch))
    assert task.feature_cache.misses == 3 and task.feature_cache.hits == 3
    for k in ("traversability", "path_logits"):
        assert torch.allclose(plain[k], first[k], atol=1e-6) and torch.equal(first[k], again[k])


def test_training_step_uses_the_cache(frozen_task, prepared_scenes: Path) -> None:
    task = frozen_task.train()
    task._cache = None  # a fresh cache for this test
    ds = TravDataset(scene_split(prepared_scenes, "all"), crop=32, image_scale=1, window_stride=8)
    batch = default_collate([ds[i] for i in range(2)])
    loss = task._shared_step(batch, "val", 3.0)
    loss.backward()
    assert torch.isfinite(loss)
    assert all(p.grad is None for p in task.net.image_encoder.backbone.parameters())
    assert any(p.grad is not None for p in task.net.image_encoder.fpn.parameters())
    task._shared_step(batch, "val", 3.0)
    assert task.feature_cache.misses == 2 and task.feature_cache.hits == 2  # the second pass hit
