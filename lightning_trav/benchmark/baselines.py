"""Baseline costmaps: height, a geometric blend tuned per site, uniform, and the LiDAR priors.

Normalised height, a hand-designed geometric blend tuned per site, uniform, and the loss's own
LiDAR priors as a costmap (``priors_costmap``, an ablation row).

The geometric costmap is the weighted sum of six terrain features, each mapped to [0, 1] with a
fixed physical scale (so one weight means the same on every site):

* ``slope``: Horn (1981) slope from the height raster, / 45 degrees;
* ``ruggedness``: Riley et al. (1999) terrain ruggedness index, sqrt of the summed squared
  height differences to the 8 neighbours, / 1 m;
* ``step``: largest absolute height difference to an 8-neighbour, / 0.5 m;
* ``vegetation``: the LiDAR-intensity cue (``inv_intensity``: low return intensity);
* ``off_way``: 1 where no OSM road, track or path is mapped (the OSM way prior);
* ``water``: the OSM water mask.

A scene with the ground model (``prepare``'s ``ground_*`` rasters) gets the terrain features
measured on the bare ground instead of on all LiDAR returns (a fair baseline: canopy
and shrubs no longer read as steep, rough, stepped terrain):

* ``slope``: ``ground_slope`` (Horn on the DTM over the vehicle footprint), / 45 degrees;
* ``ruggedness``: ``ground_roughness`` (RMS residual of the DTM about a 3x3 plane), / 0.25 m;
* ``step``: ``ground_step`` (largest DTM difference to an 8-neighbour), / 0.5 m;
* ``vegetation``: still the intensity cue. Measured on the unseen synthetic world (tuned on the
  training world, docs/constraints.md), vegetation as the mean of ``canopy_cover`` and ``chm`` / 5 m
  gave d_F@1 71.5 m against 43.3 m with the intensity cue: the drivers avoid shrubs and tall
  grass, which the canopy height does not see, more than they avoid forest floor;
* ``water``: the OSM water mask or the LiDAR's ``water_evidence``, whichever is larger.

Weights live on the simplex (they sum to 1) so the cost stays in [0, 1] and its scale against
the planner's length term is fixed; the per-site sweep visits every simplex point of a grid
(step 1/4 by default: 126 weightings for 6 features) and keeps the one whose optimal routes
have the smallest mean d_F to that site's driven trajectories, as in the paper.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from scipy import ndimage

from lightning_trav import InputError
from lightning_trav.benchmark.protocol import evaluate_trajectory
from lightning_trav.data.scene import Scene
from lightning_trav.planning import PlannerSettings
from lightning_trav.runtime.constraints import ConstraintMasks, apply_masks

GEOMETRIC_FEATURES = ("slope", "ruggedness", "step", "vegetation", "off_way", "water")
SLOPE_SCALE_RAD = math.radians(45.0)
RUGGEDNESS_SCALE_M = 1.0
STEP_SCALE_M = 0.5
GROUND_ROUGHNESS_SCALE_M = 0.25  # plane residual (RMS): a few cm on a track, decimetres in rubble or ruts
# The ground model's rasters the ground features read (scenes prepared before it lack them).
GROUND_FEATURE_RASTERS = ("ground_slope", "ground_roughness", "ground_step", "water_evidence")
# Baseline costs stay below the lethal threshold: a human may drive anywhere the map is wrong.
MAX_BASELINE_COST = 0.99
# Cost of a failed trajectory in the sweep's mean d_F: it must never make a weighting look good.
UNREACHABLE_PENALTY_M = 1e6


def fill_nearest(a: np.ndarray, what: str = "raster") -> np.ndarray:
    """Copy of ``a`` with NaN cells replaced by the nearest finite value."""
    a = np.asarray(a, dtype=np.float64)
    bad = ~np.isfinite(a)
    if not bad.any():
        return a.copy()
    if bad.all():
        raise InputError(f"{what}: no finite cell to build a costmap from")
    _, (ri, ci) = ndimage.distance_transform_edt(bad, return_indices=True)
    return a[ri, ci]


def height_costmap(scene: Scene) -> np.ndarray:
    """Elevation normalised to [0, 1] per scene (min -> 0, max -> MAX_BASELINE_COST)."""
    h = fill_nearest(scene.rasters["height"], f"{scene.path}/height.tif")
    lo, hi = float(h.min()), float(h.max())
    n = (h - lo) / (hi - lo) if hi > lo else np.zeros_like(h)
    return (n * MAX_BASELINE_COST).astype(np.float32)


def uniform_costmap(scene: Scene) -> np.ndarray:
    """Zero cost everywhere: routes minimise length only (the sanity row)."""
    return np.zeros(scene.grid.shape, np.float32)


def priors_costmap(scene: Scene) -> np.ndarray:
    """1 - the loss's LiDAR priors (intensity, slope, height gradient) averaged with their weights.

    Per cell, the T that minimises those three terms at their default weights, so what the
    priors alone say before any learning. Where the height prior is masked (next to a LiDAR hole, on
    the last row and column) it drops out of the average, as it does from the loss. The height
    prior's 95th percentile is the whole scene's (training takes it per crop), and the loss's
    per-term mask normalisation is ignored. LiDAR holes take the nearest valid cell's cost.
    """
    import torch  # the priors are the loss's own torch functions; only this method needs torch

    from lightning_trav.data.channels import build_lidar_stack
    from lightning_trav.losses import LossWeights
    from lightning_trav.priors import priors_blend

    w = LossWeights()
    lidar = torch.from_numpy(build_lidar_stack(scene.rasters, scene.meta.height_offset))[None]
    with torch.no_grad():
        t = priors_blend(lidar, (w.intensity, w.slope, w.height))[0, 0].numpy().astype(np.float64)
    t[~scene.rasters["valid"].astype(bool)] = np.nan
    cost = 1.0 - fill_nearest(t, f"{scene.path}/valid.tif")
    return np.clip(cost, 0.0, MAX_BASELINE_COST).astype(np.float32)


def _neighbour_diffs(z: np.ndarray) -> np.ndarray:
    """(8, H, W) height differences neighbour - centre, edges replicated."""
    p = np.pad(z, 1, mode="edge")
    h, w = z.shape
    out = [p[1 + dr : 1 + dr + h, 1 + dc : 1 + dc + w] - z
           for dr in (-1, 0, 1) for dc in (-1, 0, 1) if (dr, dc) != (0, 0)]
    return np.stack(out)


def horn_slope(z: np.ndarray, res: float) -> np.ndarray:
    """Slope angle (radians) by Horn's 3x3 weighted finite differences, edges replicated."""
    p = np.pad(np.asarray(z, np.float64), 1, mode="edge")
    a, b, c = p[:-2, :-2], p[:-2, 1:-1], p[:-2, 2:]
    d, f = p[1:-1, :-2], p[1:-1, 2:]
    g, h, i = p[2:, :-2], p[2:, 1:-1], p[2:, 2:]
    dzdx = ((c + 2 * f + i) - (a + 2 * d + g)) / (8 * res)
    dzdy = ((g + 2 * h + i) - (a + 2 * b + c)) / (8 * res)
    return np.arctan(np.hypot(dzdx, dzdy))


def terrain_ruggedness(z: np.ndarray) -> np.ndarray:
    """Riley's terrain ruggedness index: sqrt of the sum of squared differences to 8 neighbours."""
    return np.sqrt((_neighbour_diffs(np.asarray(z, np.float64)) ** 2).sum(axis=0))


def step_height(z: np.ndarray) -> np.ndarray:
    """Largest absolute height difference to any 8-neighbour."""
    return np.abs(_neighbour_diffs(np.asarray(z, np.float64))).max(axis=0)


def has_ground_features(scene: Scene) -> bool:
    """True when the scene holds every ground-model raster the ground features read."""
    return all(n in scene.rasters for n in GROUND_FEATURE_RASTERS)


def _ground_raster(scene: Scene, name: str, empty: float = 0.0) -> np.ndarray:
    """A ground raster as float64 with NaN (no LiDAR) filled from the nearest cell (``empty`` if none)."""
    a = np.asarray(scene.rasters[name], np.float64)
    return fill_nearest(a, f"{scene.path}/{name}.tif") if np.isfinite(a).any() else np.full(a.shape, empty)


def ground_features(scene: Scene) -> np.ndarray:
    """(6, H, W) float32 features in [0, 1] from the ground model, in GEOMETRIC_FEATURES order."""
    r = scene.rasters
    ways = (r["osm_road"] > 0) | (r["osm_track"] > 0) | (r["osm_path"] > 0)
    veg = r["inv_intensity"].astype(np.float64)
    veg = fill_nearest(veg, f"{scene.path}/inv_intensity.tif") if np.isfinite(veg).any() else np.zeros(veg.shape)
    water = np.maximum((r["osm_water"] > 0).astype(np.float64), _ground_raster(scene, "water_evidence"))
    feats = [
        _ground_raster(scene, "ground_slope") / SLOPE_SCALE_RAD,
        _ground_raster(scene, "ground_roughness") / GROUND_ROUGHNESS_SCALE_M,
        _ground_raster(scene, "ground_step") / STEP_SCALE_M,
        veg,
        (~ways).astype(np.float64),
        water,
    ]
    return np.clip(np.stack(feats), 0.0, 1.0).astype(np.float32)


def geometric_features(scene: Scene, ground: bool = True) -> np.ndarray:
    """(6, H, W) float32 features in [0, 1], in GEOMETRIC_FEATURES order.

    On the ground model when the scene has it and ``ground`` (:func:`ground_features`), else on
    all returns (``height``, ``inv_intensity``: scenes prepared before the ground model).
    """
    if ground and has_ground_features(scene):
        return ground_features(scene)
    r = scene.rasters
    z = fill_nearest(r["height"], f"{scene.path}/height.tif")
    res = scene.grid.res
    veg = r["inv_intensity"].astype(np.float64)
    veg = fill_nearest(veg, f"{scene.path}/inv_intensity.tif") if np.isfinite(veg).any() else np.zeros_like(z)
    ways = (r["osm_road"] > 0) | (r["osm_track"] > 0) | (r["osm_path"] > 0)
    feats = [
        horn_slope(z, res) / SLOPE_SCALE_RAD,
        terrain_ruggedness(z) / RUGGEDNESS_SCALE_M,
        step_height(z) / STEP_SCALE_M,
        veg,
        (~ways).astype(np.float64),
        (r["osm_water"] > 0).astype(np.float64),
    ]
    return np.clip(np.stack(feats), 0.0, 1.0).astype(np.float32)


def blend(features: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Weighted sum of (F, H, W) features, clipped below the lethal threshold."""
    w = np.asarray(weights, np.float32)
    if w.shape != (features.shape[0],):
        raise ValueError(f"blend: {w.shape[0] if w.ndim else 0} weights for {features.shape[0]} features")
    cost = np.tensordot(w, features, axes=1)
    return np.clip(cost, 0.0, MAX_BASELINE_COST).astype(np.float32)


def simplex_grid(n: int, step: float) -> np.ndarray:
    """Every weight vector of ``n`` non-negative multiples of ``step`` summing to 1, (M, n)."""
    m = round(1.0 / step)
    if m < 1 or not math.isclose(m * step, 1.0, rel_tol=1e-9):
        raise InputError(f"--sweep-step {step}: must be 1/m for a positive integer m")
    out = [c for c in itertools.product(range(m + 1), repeat=n) if sum(c) == m]
    return np.asarray(out, np.float64) / m


@dataclass
class SiteTrajectories:
    """What the sweep needs from one scene of a site: features, grid, trajectories, constraint masks.

    The masks are those the scored costmap will carry (None: none), so the weights are tuned on
    the map they are scored on.
    """

    scene_id: str
    features: np.ndarray
    grid: object
    trajectories: list[dict]
    masks: ConstraintMasks | None = None


@dataclass
class SweepResult:
    """Outcome of one per-site sweep: the best weights and the score of every weighting."""

    site: str
    weights: np.ndarray
    mean_d_frechet_m: float
    grid: np.ndarray  # (M, F) weightings tried
    scores: np.ndarray  # (M,) mean d_F of each
    n_trajectories: int
    tuned_on: list[str]  # scene ids

    def to_dict(self) -> dict:
        """JSON form (weights by feature name)."""
        return {
            "site": self.site,
            "weights": dict(zip(GEOMETRIC_FEATURES, map(float, self.weights))),
            "mean_d_frechet_m": float(self.mean_d_frechet_m),
            "n_weightings": len(self.grid),
            "n_trajectories": int(self.n_trajectories),
            "tuned_on": list(self.tuned_on),
        }


def route_scores(
    cost_of: Callable[[int, SiteTrajectories], np.ndarray], n: int, data: list[SiteTrajectories],
    settings_of: Callable[[int], PlannerSettings], tune_k: int = 1, progress: bool = False, desc: str = "sweep",
    unit: str = "candidate",
) -> np.ndarray:
    """(n, N) d_F (m) of each of ``n`` candidate costmaps on each of the N trajectories of ``data``, in order.

    Candidate ``i`` plans on ``cost_of(i, d)`` (``d.masks`` applied) with ``settings_of(i)``, each
    ``tune_k`` routes per trajectory (1: the optimal route, the one a robot takes; K times cheaper
    than the full protocol); a failed plan scores UNREACHABLE_PENALTY_M. The one tuning loop of
    the geometric weights and of a learned map's calibration (``benchmark/calibrate.py``).
    """
    n_traj = sum(len(d.trajectories) for d in data)
    scores = np.empty((n, n_traj))
    it = range(n)
    if progress:
        from tqdm import tqdm

        it = tqdm(it, desc=desc, unit=unit, leave=False)
    for i in it:
        s = settings_of(i)
        tune = replace(s, k=tune_k, mode="exact" if tune_k == 1 else s.mode)
        j = 0
        for d in data:
            cost = cost_of(i, d)
            if d.masks is not None:
                cost = apply_masks(cost, d.masks)
            for t in d.trajectories:
                r = evaluate_trajectory(cost, d.grid, t, tune, metrics=False)
                scores[i, j] = r.d_frechet_m if r.ok else UNREACHABLE_PENALTY_M
                j += 1
    return scores


def sweep_scores(
    data: list[SiteTrajectories], weightings: np.ndarray, settings: PlannerSettings, tune_k: int = 1,
    progress: bool = False, desc: str = "sweep",
) -> np.ndarray:
    """(M, N) d_F (m) of each of M geometric weightings on each of the N trajectories (:func:`route_scores`)."""
    return route_scores(lambda i, d: blend(d.features, weightings[i]), len(weightings), data, lambda i: settings,
                        tune_k, progress, desc, unit="weighting")


def sweep_weights(
    site: str,
    data: list[SiteTrajectories],
    settings: PlannerSettings,
    step: float = 0.25,
    tune_k: int = 1,
    progress: bool = False,
) -> SweepResult:
    """Exhaustive sweep of simplex weights minimising mean d_F over a site's trajectories.

    Tuning plans ``tune_k`` routes per trajectory (see :func:`sweep_scores`). Ties keep the
    first weighting in grid order, which is deterministic.
    """
    n_traj = sum(len(d.trajectories) for d in data)
    if n_traj == 0:
        raise InputError(f"site {site}: no trajectories to tune the geometric costmap on")
    grid = simplex_grid(data[0].features.shape[0], step)
    scores = sweep_scores(data, grid, settings, tune_k, progress, desc=f"sweep {site}").mean(axis=1)
    best = int(np.argmin(scores))
    return SweepResult(site, grid[best], float(scores[best]), grid, scores, n_traj, [d.scene_id for d in data])


def site_of(scene: Scene) -> str:
    """The site a scene belongs to: the one prepare recorded, else the scene is a site of its own.

    ``meta.site``; ``meta.extra['site']`` in older scenes.
    """
    return str(scene.meta.site or scene.meta.extra.get("site") or scene.meta.scene_id)
