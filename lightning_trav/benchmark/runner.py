"""One benchmark run: tune the geometric baseline per site, score every method, write the results."""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from lightning_trav import InputError
from lightning_trav.benchmark import agreement as agree
from lightning_trav.benchmark import corridors as corr
from lightning_trav.benchmark import report
from lightning_trav.benchmark.baselines import (
    GEOMETRIC_FEATURES,
    SiteTrajectories,
    SweepResult,
    blend,
    geometric_features,
    height_costmap,
    priors_costmap,
    site_of,
    sweep_weights,
    uniform_costmap,
)
from lightning_trav.benchmark.external import ExternalSpec, external_costmap
from lightning_trav.benchmark.protocol import (
    TrajectoryResult,
    evaluate_trajectory,
    split_legs,
)
from lightning_trav.benchmark.stats import best_baseline, summarize
from lightning_trav.data.scene import Scene, load_scene
from lightning_trav.geo.polyline import directness
from lightning_trav.output_dirs import safe_join
from lightning_trav.planning import PlannerSettings
from lightning_trav.runtime.constraints import Constraints, apply_masks, constraint_masks

BUILTIN_METHODS = ("learned", "geometric", "geometric_insample", "height", "uniform", "priors")


@dataclass
class Method:
    """A named costmap source: ``costmap(scene) -> (H, W)`` cost on the scene grid."""

    name: str
    kind: str  # learned | baseline | external | sanity | ablation | optimistic | oracle
    costmap: Callable[[Scene], np.ndarray]
    # the planner settings of this method's routes (None: the run's); a learned model's calibration
    # sets its length weight (runtime/calibration.py), like the robot plans on it
    settings: PlannerSettings | None = None


# A known true cost is scored as it is: the constraints are an estimate of what it already holds.
UNCONSTRAINED_KINDS = ("oracle",)


def planner_cost(m: Method, scene: Scene, constraints: Constraints) -> np.ndarray:
    """The cost the planner sees for method ``m`` on ``scene``: its costmap under the hard constraints.

    Every method but an oracle gets the same evidence (OSM water, slope, steps, LiDAR holes), so
    the table compares what each costmap adds to it; the robot builds its map the same way
    (``lightning_trav.runtime.constraints``).
    """
    c = np.asarray(m.costmap(scene))
    if c.shape != scene.grid.shape:
        raise InputError(f"{scene.path}: costmap '{m.name}' has shape {c.shape}, scene grid is {scene.grid.shape}")
    if m.kind in UNCONSTRAINED_KINDS:
        return c
    return apply_masks(c, constraint_masks(scene.rasters, constraints, str(scene.path)))


@dataclass
class RunConfig:
    """Options of one run that do not depend on the scenes."""

    settings: PlannerSettings = field(default_factory=PlannerSettings)
    constraints: Constraints = field(default_factory=Constraints)
    sweep_step: float = 0.25
    tune_k: int = 1
    figures: bool = True
    progress: bool = True
    endpoint_radius_m: float = 15.0
    corridor_frechet_m: float = 12.0
    corridor_min_dense: int = 3
    leg_m: float = 0.0  # > 0: score legs of this driven length instead of whole trajectories
    # Queries must be goal-directed: a drive that loops back is no planning query (the planner
    # returns the direct route and d_F measures the loop, not the costmap).
    min_directness: float = 0.5
    tune_max_trajectories: int = 30  # per site; the sweep plans 126 x this many routes
    # --length-weight as given (None: not given): it then overrides every learned model's calibrated one
    length_weight_given: float | None = None


@dataclass
class BenchmarkResult:
    """Everything a run produced (also written to the results folder)."""

    rows: list[TrajectoryResult]
    summary: list[dict]
    best_baseline: str | None
    weights: dict[str, dict]
    corridor_rows: list[dict]
    corridor_summary: list[dict]
    agreement_summary: list[dict]
    best_baseline_1: str | None = None  # reference of the d_F@1 columns
    weights_in_sample: dict[str, dict] = field(default_factory=dict)
    constraints: dict = field(default_factory=dict)  # the thresholds applied (table.json "constraints")
    calibrations: dict[str, dict] = field(default_factory=dict)  # learned rows: calibration + length weight planned


def queries(scene: Scene, config: RunConfig) -> list[dict]:
    """The start -> goal queries of a scene: its goal-directed trajectories (or legs with ``leg_m``).

    Goal-directed: straight start-goal distance >= ``min_directness`` x driven length.
    """
    legs = [leg for t in scene.trajectories for leg in split_legs(t, config.leg_m)]
    return [leg for leg in legs if len(leg["xy"]) >= 2 and directness(leg["xy"]) >= config.min_directness]


def cap_trajectories(data: list[SiteTrajectories], n_max: int, seed: int = 0) -> list[SiteTrajectories]:
    """At most ``n_max`` trajectories over a site's scenes, drawn without replacement by seed."""
    total = sum(len(d.trajectories) for d in data)
    if n_max <= 0 or total <= n_max:
        return data
    keep = set(np.random.default_rng(seed).choice(total, size=n_max, replace=False).tolist())
    out, i = [], 0
    for d in data:
        mine = [t for j, t in enumerate(d.trajectories, start=i) if j in keep]
        i += len(d.trajectories)
        if mine:
            out.append(SiteTrajectories(d.scene_id, d.features, d.grid, mine, d.masks))
    return out


TUNED_SITE = "train split of the site"
TUNED_GLOBAL = "global: train split of every site"
TUNED_IN_SAMPLE = "in-sample: the evaluated trajectories (optimistic)"


def _tuning_data(scene: Scene, config: RunConfig) -> SiteTrajectories:
    return SiteTrajectories(scene.scene_id, geometric_features(scene), scene.grid, queries(scene, config),
                            constraint_masks(scene.rasters, config.constraints, str(scene.path)))


def _sweep(site: str, data: list[SiteTrajectories], config: RunConfig) -> SweepResult:
    data = cap_trajectories(data, config.tune_max_trajectories)
    return sweep_weights(site, data, config.settings, config.sweep_step, config.tune_k, config.progress)


def tune_geometric(
    eval_scenes: list[Scene], tune_dirs: list[Path], config: RunConfig, in_sample: bool = False
) -> tuple[dict[str, SweepResult], dict[str, str]]:
    """Weights of the geometric costmap per evaluated site, and what each was tuned on.

    Out of sample (the default) a site is tuned on its own scenes among ``tune_dirs`` (the
    training split), a site without any there on every tuning scene ("global"); an evaluated
    scene is never read for tuning, even when it is in ``tune_dirs``. ``in_sample`` tunes each
    site on the evaluated trajectories themselves (the paper's per-site tuning): an optimistic
    baseline that fits the test drives, reported as its own row.
    """
    sites = sorted({site_of(s) for s in eval_scenes})
    if in_sample:
        out = {}
        for site in sites:
            data = [_tuning_data(s, config) for s in eval_scenes if site_of(s) == site and s.trajectories]
            if sum(len(d.trajectories) for d in data):
                out[site] = _sweep(site, data, config)
        return out, dict.fromkeys(out, TUNED_IN_SAMPLE)
    evaluated = {Path(s.path).resolve() for s in eval_scenes}
    by_site: dict[str, list[SiteTrajectories]] = defaultdict(list)
    for d in tune_dirs:
        if Path(d).resolve() in evaluated:
            continue
        sc = load_scene(d, with_rgb=False)
        data = _tuning_data(sc, config)
        if data.trajectories:
            by_site[site_of(sc)].append(data)
    if not by_site:
        raise InputError(
            f"{(list(tune_dirs) or [Path(eval_scenes[0].path).parent])[0]}: no training-split trajectories outside "
            "the evaluated scenes to tune the geometric baseline on (see --tune-split, --tune-scenes; "
            "--tune-in-sample adds the optimistic in-sample row)")
    out, how = {}, {}
    global_sweep = None
    for site in sites:
        if by_site.get(site):
            out[site], how[site] = _sweep(site, by_site[site], config), TUNED_SITE
            continue
        if global_sweep is None:
            global_sweep = _sweep("global", [d for s in sorted(by_site) for d in by_site[s]], config)
        out[site], how[site] = global_sweep, TUNED_GLOBAL
    return out, how


def builtin_method(name: str, weights: dict[str, SweepResult], weights_in_sample: dict | None = None) -> Method:
    """The Method object of a built-in baseline."""
    if name == "height":
        return Method("height", "baseline", height_costmap)
    if name == "uniform":
        return Method("uniform", "sanity", uniform_costmap)
    if name == "priors":  # the training targets, not a baseline of the paper: never the reference
        return Method("priors", "ablation", priors_costmap)
    if name in ("geometric", "geometric_insample"):
        table = weights if name == "geometric" else (weights_in_sample or {})

        def geo(scene: Scene) -> np.ndarray:
            sw = table.get(site_of(scene))
            if sw is None:
                raise InputError(f"{scene.path}: no tuned geometric weights for site {site_of(scene)}")
            return blend(geometric_features(scene), sw.weights)

        # In-sample weights fit the test drives: kind 'optimistic', never the reference baseline.
        return Method(name, "baseline" if name == "geometric" else "optimistic", geo)
    raise InputError(f"--methods: unknown method '{name}'")


def external_method(spec: ExternalSpec, kind: str = "external") -> Method:
    """Method scoring one external costmap pattern (kind 'oracle' for a known true cost)."""
    return Method(spec.name, kind, lambda scene: external_costmap(spec, scene.scene_id, scene.grid))


def run_benchmark(
    scene_dirs: list[Path],
    out: Path,
    *,
    builtins: tuple[str, ...] = ("geometric", "height", "uniform"),
    learned: list = (),
    externals: list[ExternalSpec] = (),
    oracles: list[ExternalSpec] = (),
    tune_dirs: list[Path] = (),
    config: RunConfig | None = None,
    run_info: dict | None = None,
) -> BenchmarkResult:
    """Score every method on every trajectory of ``scene_dirs`` and write the results folder."""
    config = config or RunConfig()
    if not scene_dirs:
        raise InputError("benchmark: no scenes selected (check --scenes and --split)")
    out = Path(out)
    need_rgb = bool(learned)
    # Imagery (the largest raster) is read per scene in the loop below, only for learned models.
    scenes = [load_scene(d, with_rgb=False) for d in scene_dirs]
    if not any(s.trajectories for s in scenes):
        raise InputError(f"{scene_dirs[0].parent}: the selected scenes hold no trajectories to benchmark against")
    t0 = time.perf_counter()
    weights, tuned_how, w_in, how_in = {}, {}, {}, {}
    if "geometric" in builtins:
        weights, tuned_how = tune_geometric(scenes, list(tune_dirs), config)
    if "geometric_insample" in builtins:
        w_in, how_in = tune_geometric(scenes, [], config, in_sample=True)
    tune_s = time.perf_counter() - t0

    methods: list[Method] = [Method(m.name, m.kind, m.costmap, _learned_settings(m, config)) for m in learned]
    methods += [builtin_method(b, weights, w_in) for b in builtins if b != "learned"]
    methods += [external_method(e) for e in externals]
    methods += [external_method(e, "oracle") for e in oracles]
    names = [m.name for m in methods]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise InputError(f"benchmark: method name(s) {sorted(dup)} used twice; give each costmap its own NAME")
    kinds = {m.name: m.kind for m in methods}

    rows: list[TrajectoryResult] = []
    c_rows: list[dict] = []
    a_rows: list[dict] = []
    oracle_names = [m.name for m in methods if m.kind == "oracle"]
    per_scene = {s.scene_id: queries(s, config) for s in scenes}
    total = sum(len(q) for q in per_scene.values())
    bar = None
    if config.progress:
        from tqdm import tqdm

        bar = tqdm(total=total, desc="benchmark", unit="traj")
    for scene in scenes:
        if need_rgb:
            scene = load_scene(scene.path, with_rgb=True)
        costmaps = {m.name: planner_cost(m, scene, config.constraints) for m in methods}
        scene_rows = []
        for t in per_scene[scene.scene_id]:
            for m in methods:
                scene_rows.append(evaluate_trajectory(costmaps[m.name], scene.grid, t, m.settings or config.settings,
                                                      scene=scene.scene_id, method=m.name))
            if bar is not None:
                bar.update(1)
        pairs = corr.find_corridor_pairs(
            scene.scene_id, scene.trajectories, endpoint_radius_m=config.endpoint_radius_m,
            frechet_threshold_m=config.corridor_frechet_m, min_dense=config.corridor_min_dense,
            step_m=scene.grid.res,
        )
        for name, c in costmaps.items():
            c_rows += corr.corridor_rows(pairs, name, c, scene.grid)
        a_rows += agree.agreement_rows(scene.scene_id, costmaps, oracle_names)
        report.write_routes_geojson(safe_join(out / "routes", f"{scene.scene_id}.geojson"), scene.scene_id, scene.grid,
                                    per_scene[scene.scene_id], scene_rows)
        if config.figures:
            report.plot_scene(safe_join(out / "figures", f"{scene.scene_id}.png"), scene.scene_id, scene.grid, costmaps,
                              per_scene[scene.scene_id], scene_rows)
        rows += scene_rows
    if bar is not None:
        bar.close()

    summary, best = summarize(rows, kinds)
    best_1 = best_baseline(rows, kinds, "d_frechet_1_m")
    # Paired corridor comparison against the first learned model (e.g. ablation A vs D).
    c_summary = corr.corridor_summary(c_rows, reference=learned[0].name if learned else None)
    report.write_rows_csv(out / "rows.csv", rows)
    report.write_corridors_csv(out / "corridors.csv", c_rows)
    if c_summary:
        report.write_text(out / "corridors.md", corr.corridor_markdown(c_summary))
    a_summary = agree.agreement_summary(a_rows)
    if a_rows:
        report.write_text(out / "oracle_agreement.csv", report.csv_text(agree.AGREEMENT_COLUMNS, a_rows))
    if config.figures:
        report.plot_d_frechet(out / "figures" / "d_frechet.png", rows, list(kinds))
    constraints_doc = {**config.constraints.to_dict(), "applied_to": "every method but oracles"}
    w_doc = {site: {**sw.to_dict(), "tuned_on_kind": tuned_how.get(site, "")} for site, sw in weights.items()}
    w_in_doc = {site: {**sw.to_dict(), "tuned_on_kind": how_in.get(site, "")} for site, sw in w_in.items()}
    calibrations = {m.name: {**m.calibration.to_dict(),
                             "length_weight_planned": (_learned_settings(m, config) or config.settings).length_weight}
                    for m in learned if hasattr(m, "calibration")}
    extra = {
        "best_baseline_1": best_1,
        "calibrations": calibrations,
        "settings": asdict(config.settings),
        "constraints": constraints_doc,
        "sweep": {"step": config.sweep_step, "tune_k": config.tune_k, "features": list(GEOMETRIC_FEATURES),
                  "max_trajectories_per_site": config.tune_max_trajectories, "seconds": tune_s},
        "leg_m": config.leg_m,
        "geometric_weights": w_doc,
        "geometric_insample_weights": w_in_doc,
        "scenes": [s.scene_id for s in scenes],
        "n_trajectories": total,
        "corridors": {"endpoint_radius_m": config.endpoint_radius_m, "frechet_threshold_m": config.corridor_frechet_m,
                      "min_dense": config.corridor_min_dense, "summary": c_summary},
        "oracle_agreement": a_summary,
        "run": run_info or {},
        "status_counts": _status_counts(rows),
    }
    report.write_summary(out, summary, best, extra, best_1)
    return BenchmarkResult(rows, summary, best, w_doc, c_rows, c_summary, a_summary, best_1, w_in_doc, constraints_doc,
                           calibrations)


def _learned_settings(m, config: RunConfig) -> PlannerSettings | None:
    """A learned model's planner settings: its calibration's length weight unless --length-weight was given."""
    if not hasattr(m, "planner_settings"):
        return None
    return m.planner_settings(config.settings, config.length_weight_given)


def _status_counts(rows: list[TrajectoryResult]) -> dict[str, dict[str, int]]:
    out: dict[str, dict[str, int]] = defaultdict(lambda: defaultdict(int))
    for r in rows:
        out[r.method][r.status] += 1
    return {m: dict(v) for m, v in out.items()}
