"""Baseline costmaps: terrain features on known surfaces, and the per-site weight sweep."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from rasterio.crs import CRS
from scipy.ndimage import gaussian_filter

from lightning_trav.benchmark.baselines import (
    GEOMETRIC_FEATURES,
    MAX_BASELINE_COST,
    SiteTrajectories,
    blend,
    fill_nearest,
    geometric_features,
    height_costmap,
    horn_slope,
    priors_costmap,
    simplex_grid,
    step_height,
    sweep_weights,
    terrain_ruggedness,
)
from lightning_trav.data.channels import LIDAR_CHANNELS
from lightning_trav.data.scene import load_scene
from lightning_trav.geo.grid import SceneGrid
from lightning_trav.planning import PlannerSettings
from tests.helpers.drives import optimal_drives


def test_horn_slope_of_a_plane():
    res = 0.5
    rr, cc = np.mgrid[0:20, 0:30].astype(np.float64)
    z = 0.3 * cc * res - 0.4 * rr * res  # dz/dx = 0.3, dz/dy = 0.4 (rows run south)
    s = horn_slope(z, res)
    assert np.allclose(s[1:-1, 1:-1], math.atan(0.5))


def test_ruggedness_and_step_of_a_single_bump():
    z = np.zeros((7, 7))
    z[3, 3] = 2.0
    tri = terrain_ruggedness(z)
    assert tri[3, 3] == pytest.approx(math.sqrt(8 * 4.0))  # 8 neighbours, each 2 m lower
    assert tri[2, 2] == pytest.approx(2.0)  # one neighbour differs by 2 m
    assert tri[0, 0] == 0.0
    st = step_height(z)
    assert st[3, 3] == 2.0 and st[2, 3] == 2.0 and st[0, 0] == 0.0


def test_fill_nearest_and_features_have_no_nan(prepared_scenes):
    a = np.array([[1.0, np.nan, 3.0]])
    assert fill_nearest(a).tolist() in ([[1.0, 1.0, 3.0]], [[1.0, 3.0, 3.0]])
    scene = load_scene(min(prepared_scenes.glob("s*")), with_rgb=False)
    f = geometric_features(scene)
    assert f.shape == (len(GEOMETRIC_FEATURES), *scene.grid.shape)
    assert np.isfinite(f).all() and f.min() >= 0 and f.max() <= 1
    h = height_costmap(scene)
    assert np.isfinite(h).all() and h.min() == 0.0 and h.max() == pytest.approx(MAX_BASELINE_COST)
    # off_way is 0 on the mapped track, water 1 on the mapped pond
    assert f[GEOMETRIC_FEATURES.index("off_way")][scene.rasters["osm_track"] > 0].max() == 0.0
    assert f[GEOMETRIC_FEATURES.index("water")][scene.rasters["osm_water"] > 0].min() == 1.0


def _prior_scene(rasters: dict) -> SimpleNamespace:
    return SimpleNamespace(rasters=rasters, meta=SimpleNamespace(height_offset=100.0), path="s")


def _rasters(shape: tuple[int, int]) -> dict:
    r = {name: np.zeros(shape, np.float32) for name in LIDAR_CHANNELS}
    r["height"][:] = 102.0  # flat: height prior 1
    r["inv_intensity"][:] = 0.4  # intensity prior 0.6
    r["valid"][:] = 1.0
    return r


def test_priors_costmap_by_hand():
    rasters = _rasters((6, 8))
    rasters["slope"][1, 2] = 0.445  # one sigma: slope prior exp(-1/2)
    c = priors_costmap(_prior_scene(rasters))
    flat = 1.0 - (0.05 * 0.6 + 0.02 * 1.0 + 0.02 * 1.0) / 0.09
    assert c.dtype == np.float32 and c.shape == (6, 8)
    assert c[0, 0] == pytest.approx(flat, abs=1e-6)
    assert c[1, 2] == pytest.approx(1.0 - (0.05 * 0.6 + 0.02 * math.exp(-0.5) + 0.02) / 0.09, abs=1e-6)


def test_priors_costmap_drops_the_height_prior_where_the_loss_masks_it():
    rasters = _rasters((6, 8))
    rasters["height"][:, ::2] += 1.0  # a washboard: every cell's gradient is at the 95th percentile
    rasters["valid"][2:4, 4:6] = 0.0  # a 2 x 2 LiDAR hole
    c = priors_costmap(_prior_scene(rasters))
    g = math.exp(-1.0 / (2 * 0.5**2))  # height prior at the clamp, g = 1
    rough = 1.0 - (0.05 * 0.6 + 0.02 + 0.02 * g) / 0.09
    no_height = 1.0 - (0.05 * 0.6 + 0.02) / 0.07
    assert c[0, 0] == pytest.approx(rough, abs=1e-6)
    # left of and above the hole, and on the last row/column, a forward difference leaves the
    # valid cells: no height term there, as in the loss
    for rc in ((2, 3), (1, 4), (5, 0), (0, 7)):
        assert c[rc] == pytest.approx(no_height, abs=1e-6), rc
    # hole cells copy their nearest valid cell: (2, 4) one left of it, (3, 5) a rough neighbour
    assert c[2, 4] == pytest.approx(no_height, abs=1e-6)
    assert c[3, 5] == pytest.approx(rough, abs=1e-6)


def test_simplex_grid():
    g = simplex_grid(6, 0.25)
    assert g.shape == (math.comb(9, 5), 6)
    assert np.allclose(g.sum(axis=1), 1.0) and g.min() >= 0
    assert len({tuple(r) for r in g}) == len(g)


def _site(seed: int, true_w: np.ndarray, n_traj: int = 6, size: int = 40) -> SiteTrajectories:
    """Features of distinct spatial character; trajectories = optimal routes on the true cost."""
    rng = np.random.default_rng(seed)
    feats = []
    for sigma in (2.0, 3.0, 4.0, 2.5, 5.0, 3.5):
        f = gaussian_filter(rng.standard_normal((size, size)), sigma)
        feats.append((f - f.min()) / np.ptp(f))
    feats = np.stack(feats).astype(np.float32)
    grid = SceneGrid(CRS.from_epsg(26910), 500_000.0, 4_900_000.0, 1.0, size, size)
    cost = blend(feats, true_w)
    trajs = optimal_drives(cost, grid, n_traj, rng, 0.05)
    return SiteTrajectories(f"site{seed}", feats, grid, trajs)


@pytest.mark.parametrize("true_w", [(0.5, 0.0, 0.25, 0.0, 0.25, 0.0), (0.0, 0.75, 0.0, 0.0, 0.0, 0.25)])
def test_sweep_recovers_the_true_weights(true_w):
    true_w = np.asarray(true_w)
    data = [_site(1, true_w), _site(2, true_w, n_traj=3)]  # a site of two scenes
    res = sweep_weights("site", data, PlannerSettings(length_weight=0.05), step=0.25, tune_k=1)
    assert res.n_trajectories == 9 and len(res.grid) == 126
    i_true = int(np.flatnonzero(np.all(np.isclose(res.grid, true_w), axis=1))[0])
    assert res.scores[i_true] == pytest.approx(0.0, abs=1e-9)  # the drives are its optimal routes
    np.testing.assert_allclose(res.weights, true_w)
    assert res.mean_d_frechet_m == pytest.approx(0.0, abs=1e-9)
    # every other weighting plans some route differently
    assert np.sort(res.scores)[1] > 0.1
