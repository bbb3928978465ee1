"""Route quality during training: plan on validation trajectories and measure d_F in metres.

The loss is a poor guide to the routes a model gives (30 epochs gave worse routes than 6), so
``fit`` selects and stops by what the benchmark measures. For a capped, fixed set of validation
trajectories the model's T is predicted over each whole scene (the tiled inference of
``predict``), the planner's cost is the one constraints definition
(:func:`lightning_trav.runtime.constraints.constrained_cost` of 1 - T) and the benchmark's own
protocol (:func:`lightning_trav.benchmark.protocol.evaluate_trajectory`, K = ``VAL_K`` as the
benchmark plans) gives d_F@1 (candidate 0, the route the robot drives) and d_F@K (the closest of
K) between the planned routes and the drive, and the standard error of d_F@1 over the drives
(does the validation set resolve the differences selection acts on?). Queries are the
benchmark's (:func:`lightning_trav.benchmark.runner.queries`: goal-directed trajectories only).

Where a scene has a known true cost (the synthetic world's ``truth/<scene>_cost.tif``, found
beside the raw files the scene was prepared from, or a ``{scene}`` pattern), the same planner
cost is also compared with it (:func:`lightning_trav.benchmark.agreement.agreement`, the
benchmark's oracle agreement): Spearman on passable cells and the mean cost on lethal ones.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lightning_trav.data.scene import Scene, load_scene
from lightning_trav.runtime.constraints import Constraints, constrained_cost

log = logging.getLogger(__name__)

METRIC = "val_dfrechet_m"  # what the default checkpoint callback monitors
METRIC_K = "val_dfrechet_k_m"  # d_F@K, the closest of VAL_K candidates
METRIC_SE = "val_dfrechet_se_m"  # standard error of METRIC over the validation drives
FALLBACK_METRIC = "val_loss"  # what it monitors when no scene holds a route to score
VAL_K = 4  # candidates per query, the benchmark's K: d_F@K beside d_F@1
TRUTH_AUTO = "auto"  # find the synthetic world's truth beside the scene's raw inputs

PredictFn = Callable[[Scene], np.ndarray]  # a loaded scene -> T (H, W) on its grid


@dataclass(frozen=True)
class RouteQuery:
    """One scored trajectory: the scene folder it lies in and the trajectory (``xy`` in the scene CRS)."""

    scene_dir: Path
    trajectory: dict


@dataclass
class RouteScores:
    """d_F@1 and d_F@K (m) of every query that could be planned, the failures, the T maps, truth agreement."""

    d_frechet_m: list[float] = field(default_factory=list)  # d_F@1
    failed: int = 0
    maps: dict[str, np.ndarray] = field(default_factory=dict)  # scene id -> T, the first ``n_maps`` scenes
    d_frechet_k_m: list[float] = field(default_factory=list)  # d_F@K, same queries, same order
    truth: dict[str, dict] = field(default_factory=dict)  # scene id -> agreement() with its true cost

    @property
    def mean(self) -> float:
        """Mean d_F@1 in metres; NaN when no route was planned."""
        return float(np.mean(self.d_frechet_m)) if self.d_frechet_m else math.nan

    @property
    def mean_k(self) -> float:
        """Mean d_F@K in metres; NaN when no route was planned."""
        return float(np.mean(self.d_frechet_k_m)) if self.d_frechet_k_m else math.nan

    @property
    def se(self) -> float:
        """Standard error of the mean d_F@1 over the drives (sample s.d. / sqrt(n)); NaN below 2 routes."""
        return standard_error(sum(self.d_frechet_m), sum(x * x for x in self.d_frechet_m), len(self.d_frechet_m))

    def truth_mean(self, key: str) -> float:
        """Mean over the scenes with a truth of one agreement value (``spearman``, ``cost_on_lethal``)."""
        v = [a[key] for a in self.truth.values() if math.isfinite(a[key])]
        return float(np.mean(v)) if v else math.nan


def standard_error(total: float, total_sq: float, n: float) -> float:
    """Standard error of a mean from the sum, the sum of squares and the count (sums add across processes)."""
    if n < 2:
        return math.nan
    var = max(0.0, (total_sq - total * total / n) / (n - 1))
    return math.sqrt(var / n)


def truth_path(scene: Scene, truth: str | None = TRUTH_AUTO) -> Path | None:
    """The known true cost of a scene, or None: ``auto`` looks for the synthetic world's truth.

    ``synth`` writes ``truth/<scene>_cost.tif`` beside the raw modality folders (``pointcloud/``
    ...) that ``prepare`` records in ``meta.json``'s sources; any other string is a pattern with
    ``{scene}`` (the benchmark's ``--oracle-costmap``); None turns the comparison off.
    """
    if not truth:
        return None
    if truth != TRUTH_AUTO:
        from lightning_trav.benchmark.external import ExternalSpec

        p = ExternalSpec("truth", truth).path_for(scene.scene_id)
        return p if p.is_file() else None
    from lightning_trav.synth.config import TRUTH_DIR

    src = scene.meta.sources.get("lidar") or scene.meta.sources.get("imagery")
    if not src:
        return None
    p = Path(src).parent.parent / TRUTH_DIR / f"{scene.scene_id}_cost.tif"
    return p if p.is_file() else None


def select_routes(scene_dirs: Sequence[str | Path], n_max: int) -> list[RouteQuery]:
    """At most ``n_max`` benchmark queries over the scenes, spread evenly over them in a fixed order.

    Deterministic (sorted scenes, evenly spaced picks), so every epoch and every rerun scores
    the same trajectories and the metric changes only with the model.
    """
    from lightning_trav.benchmark.runner import RunConfig, queries

    if n_max <= 0:
        return []
    config = RunConfig()
    found: list[RouteQuery] = []
    for d in sorted(Path(p) for p in scene_dirs):
        scene = load_scene(d, with_rgb=False)
        found.extend(RouteQuery(d, q) for q in queries(scene, config))
    if len(found) <= n_max:
        return found
    picks = np.unique(np.linspace(0, len(found) - 1, n_max).round().astype(int))
    return [found[i] for i in picks]


def score_routes(
    predict: PredictFn,
    routes: Sequence[RouteQuery],
    constraints: Constraints,
    map_dirs: Sequence[str | Path] = (),
    k: int = VAL_K,
    truth: str | None = None,
) -> RouteScores:
    """Plan K candidates on the constrained cost of each route's scene and score them against the drive.

    Scenes are loaded one at a time (memory: one scene); ``map_dirs`` are scenes whose T is
    also returned (for the logged images), predicted once even when they also hold routes.
    ``truth`` (see :func:`truth_path`): every predicted scene with a true cost is also scored
    against it.
    """
    from lightning_trav.benchmark.agreement import agreement
    from lightning_trav.benchmark.external import load_external_costmap
    from lightning_trav.benchmark.protocol import PlanSettings, evaluate_trajectory

    settings = PlanSettings(k=k)
    by_scene: dict[Path, list[dict]] = {}
    for q in routes:
        by_scene.setdefault(Path(q.scene_dir), []).append(q.trajectory)
    wanted_maps = [Path(d) for d in map_dirs]
    for d in wanted_maps:
        by_scene.setdefault(d, [])
    out = RouteScores()
    for d, trajs in by_scene.items():
        scene = load_scene(d)
        t = predict(scene)
        if d in wanted_maps:
            out.maps[scene.scene_id] = t
        true_cost = truth_path(scene, truth)
        if not trajs and true_cost is None:
            continue
        cost = constrained_cost(1.0 - np.asarray(t, np.float64), scene.rasters, constraints, str(scene.path))
        if true_cost is not None:
            out.truth[scene.scene_id] = agreement(cost, load_external_costmap(true_cost, scene.grid))
        for traj in trajs:
            res = evaluate_trajectory(cost, scene.grid, traj, settings, scene=scene.scene_id, metrics=False)
            if res.ok:
                out.d_frechet_m.append(float(res.d_frechet_1_m))
                out.d_frechet_k_m.append(float(res.d_frechet_m))
            else:
                out.failed += 1
                log.debug("%s %s: %s", scene.scene_id, res.trajectory_id, res.error)
    return out


def retarget_checkpoints(callbacks: Sequence, metric: str = METRIC, fallback: str = FALLBACK_METRIC) -> list:
    """Point every ModelCheckpoint that monitors ``metric`` at ``fallback`` (filename too); the changed ones.

    Used when no scene holds a route to score: the metric would be NaN in every epoch and the
    "best" checkpoint would stay the first epoch's.
    """
    from lightning.pytorch.callbacks import ModelCheckpoint

    changed = []
    for cb in callbacks:
        if isinstance(cb, ModelCheckpoint) and cb.monitor == metric:
            cb.monitor = fallback
            if cb.filename:
                cb.filename = cb.filename.replace(metric, fallback)
            changed.append(cb)
    return changed
