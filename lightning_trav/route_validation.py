"""Route quality during training: plan on validation trajectories and measure d_F in metres.

The loss is a poor guide to the routes a model gives (30 epochs gave worse routes than 6), so
``fit`` selects and stops by what the benchmark measures. For a capped, fixed set of validation
trajectories the model's T is predicted over each whole scene (the tiled inference of
``predict``), the planner's cost is the one constraints definition
(:func:`lightning_trav.runtime.constraints.constrained_cost` of 1 - T) and the benchmark's own
protocol (:func:`lightning_trav.benchmark.protocol.evaluate_trajectory`, K = 1: the route the
robot drives) gives d_F@1 between the planned route and the drive. Queries are the benchmark's
(:func:`lightning_trav.benchmark.runner.queries`: goal-directed trajectories only).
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
FALLBACK_METRIC = "val_loss"  # what it monitors when no scene holds a route to score

PredictFn = Callable[[Scene], np.ndarray]  # a loaded scene -> T (H, W) on its grid


@dataclass(frozen=True)
class RouteQuery:
    """One scored trajectory: the scene folder it lies in and the trajectory (``xy`` in the scene CRS)."""

    scene_dir: Path
    trajectory: dict


@dataclass
class RouteScores:
    """d_F@1 (m) of every query that could be planned, the failures, and the T maps predicted."""

    d_frechet_m: list[float] = field(default_factory=list)
    failed: int = 0
    maps: dict[str, np.ndarray] = field(default_factory=dict)  # scene id -> T, the first ``n_maps`` scenes

    @property
    def mean(self) -> float:
        """Mean d_F@1 in metres; NaN when no route was planned."""
        return float(np.mean(self.d_frechet_m)) if self.d_frechet_m else math.nan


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
) -> RouteScores:
    """Plan K = 1 on the constrained cost of each route's scene and score it against the drive.

    Scenes are loaded one at a time (memory: one scene); ``map_dirs`` are scenes whose T is
    also returned (for the logged images), predicted once even when they also hold routes.
    """
    from lightning_trav.benchmark.protocol import PlanSettings, evaluate_trajectory

    settings = PlanSettings(k=1)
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
        if not trajs:
            continue
        cost = constrained_cost(1.0 - np.asarray(t, np.float64), scene.rasters, constraints, str(scene.path))
        for traj in trajs:
            res = evaluate_trajectory(cost, scene.grid, traj, settings, scene=scene.scene_id, metrics=False)
            if res.ok:
                out.d_frechet_m.append(float(res.d_frechet_1_m))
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
