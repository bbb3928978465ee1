"""The geometric baseline on the ground model: a forest on flat ground is flat, a bank and a wall are not."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
from rasterio.crs import CRS

from lightning_trav.benchmark.baselines import GEOMETRIC_FEATURES, geometric_features, has_ground_features
from lightning_trav.geo.grid import SceneGrid
from tests.benchmark.test_constraints_ground import BANK, FOREST, WALL, N, _terrain_scene


def _scene(rasters: dict) -> SimpleNamespace:
    r = dict(rasters, inv_intensity=np.where(np.arange(N)[:, None] >= 28, 0.9, 0.2) + np.zeros((N, N)))
    grid = SceneGrid(CRS.from_epsg(32633), 400_000.0, 5_000_000.0, 1.0, N, N)
    return SimpleNamespace(rasters=r, grid=grid, path="terrain_scene", scene_id="terrain_scene")


def _feature(f: np.ndarray, name: str) -> np.ndarray:
    return f[GEOMETRIC_FEATURES.index(name)]


def test_ground_features_see_the_terrain_under_the_forest():
    scene = _scene(_terrain_scene())
    assert has_ground_features(scene)
    ground = geometric_features(scene)
    returns = geometric_features(scene, ground=False)
    for name in ("slope", "step", "ruggedness"):
        # all returns: canopy heights read as rough, stepped, steep terrain; the ground is flat there
        assert _feature(returns, name)[FOREST].mean() > 0.3, name
        assert _feature(ground, name)[FOREST][1:].max() < 0.05, name
    assert _feature(ground, "slope")[BANK].min() > 0.7  # 35 of 45 degrees
    assert _feature(ground, "step")[WALL].min() == 1.0  # 2 m over the 0.5 m scale
    np.testing.assert_array_equal(_feature(ground, "vegetation"), _feature(returns, "vegetation"))  # intensity cue


def test_a_scene_without_the_ground_model_keeps_the_all_returns_features():
    full = _scene(_terrain_scene())
    old = _scene({k: v for k, v in full.rasters.items() if k not in ("ground_roughness", "ground_step")})
    assert not has_ground_features(old)
    np.testing.assert_array_equal(geometric_features(old), geometric_features(full, ground=False))


def test_water_evidence_joins_the_water_feature():
    r = _terrain_scene()
    r["water_evidence"] = np.zeros((N, N), np.float32)
    r["water_evidence"][30:33, 5:9] = 0.8
    f = _feature(geometric_features(_scene(r)), "water")
    assert np.allclose(f[30:33, 5:9], 0.8) and int((f > 0).sum()) == 12
