"""``python -m lightning_trav benchmark``: planned routes vs human driving on held-out scenes."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from lightning_trav import InputError
from lightning_trav.benchmark.external import parse_costmap_spec
from lightning_trav.benchmark.runner import BUILTIN_METHODS, RunConfig, run_benchmark
from lightning_trav.cli.parsers import command_parser
from lightning_trav.cli_errors import run_cli
from lightning_trav.output_dirs import (
    LOCK_NAME,
    check_replaceable,
    folder_lock,
    remove_stale_partials,
    staged_dir,
)
from lightning_trav.planning import DEFAULTS, MODES, PlannerSettings
from lightning_trav.runtime.constraints import Constraints, add_constraint_args, constraints_from_args


def build_parser() -> argparse.ArgumentParser:
    """Argument parser of the benchmark subcommand."""
    p = command_parser(
        "benchmark",
        description="Plan K candidate routes per held-out human trajectory on each costmap and report per "
        "method d_F@1 (the cheapest route, what the robot drives) and d_F@K (the closest of K), r_c, r_d.",
    )
    p.add_argument("--scenes", required=True, type=Path, help="prepared scenes folder (index.json)")
    p.add_argument("--split", default="test", help="train | val | test | all (default test)")
    p.add_argument("--split-file", type=Path, default=None, help="JSON split file (as used for training)")
    p.add_argument("--seed", type=int, default=0, help="seed of the scene split when no split file is given")
    p.add_argument("--model", action="append", default=[], metavar="[NAME=]PATH",
                   help="learned model, .ckpt or .onnx (repeat for several variants, e.g. A=a.ckpt)")
    p.add_argument("--costmap", action="append", default=[], metavar="NAME=PATTERN",
                   help="external costmap GeoTIFF per scene; {scene} in PATTERN is the scene id")
    p.add_argument("--oracle-costmap", action="append", default=[], metavar="NAME=PATTERN",
                   help="a known true cost per scene (e.g. the synthetic world's truth/{scene}_cost.tif): "
                   "scored like --costmap but never the reference baseline")
    p.add_argument("--methods", nargs="*", default=None, choices=BUILTIN_METHODS,
                   help="built-in methods to score (default: learned if --model, geometric, height, "
                   "uniform, priors); give none to score only --costmap files")
    d = DEFAULTS
    p.add_argument("--k", type=int, default=d.k, help=f"candidate routes per trajectory (default {d.k})")
    p.add_argument("--mode", default=d.mode, choices=MODES, help=f"candidate planner (default {d.mode})")
    p.add_argument("--length-weight", type=float, default=None,
                   help=f"planner length term per cell (default {d.length_weight}; a learned model recording a "
                   "calibration plans at its calibrated one unless this is given)")
    p.add_argument("--no-calibration", action="store_true",
                   help="score learned models as C = 1 - T at --length-weight, ignoring the T-to-cost calibration "
                   "they record (`lightning-trav calibrate`)")
    p.add_argument("--lethal", type=float, default=d.lethal,
                   help=f"cost at or above which a cell is impassable (default {d.lethal})")
    p.add_argument("--snap-radius", type=float, default=d.snap_radius_m,
                   help=f"metres an endpoint may move to the nearest traversable cell (default {d.snap_radius_m:g})")
    p.add_argument("--alt-cells", type=int, default=d.alt_cells,
                   help=f"distinct mode: on a costmap of more cells, alternatives are searched on it pooled to at most "
                   f"this many (default {d.alt_cells}; the cheapest route is always exact)")
    p.add_argument("--tune-split", default="train",
                   help="split whose trajectories tune the geometric weights: each site on its own scenes there, "
                   "a site without any on all of them ('global'); evaluated scenes are never read (default train)")
    p.add_argument("--tune-scenes", type=Path, default=None,
                   help="scenes folder the tuning split comes from (default --scenes; e.g. the training world "
                   "when benchmarking an unseen one)")
    p.add_argument("--tune-split-file", type=Path, default=None,
                   help="split file of --tune-scenes (default --split-file when --tune-scenes is not given)")
    p.add_argument("--tune-in-sample", action="store_true",
                   help="also score 'geometric_insample': weights tuned on the evaluated trajectories "
                   "(the paper's per-site tuning; optimistic, never the reference)")
    p.add_argument("--sweep-step", type=float, default=0.25, help="weight grid step of the sweep (1/m)")
    p.add_argument("--tune-k", type=int, default=1, help="routes per trajectory during the sweep (default 1)")
    p.add_argument("--tune-max-trajectories", type=int, default=30,
                   help="trajectories per site the sweep plans on, drawn by seed (0: all; default 30, within 1 m "
                   "of tuning on all: benchmarks/tune_size.py, README)")
    p.add_argument("--min-directness", type=float, default=0.5,
                   help="score only goal-directed trajectories: straight start-goal distance >= this x "
                        "driven length (default 0.5; 0 scores all)")
    p.add_argument("--leg-m", type=float, default=0.0,
                   help="score consecutive legs of this many driven metres instead of whole trajectories "
                   "(for traces that chain trips or loop; default 0: whole trajectories)")
    p.add_argument("--tile", type=int, default=None, help="inference tile (LiDAR cells) of the learned model")
    p.add_argument("--corridor-radius", type=float, default=15.0, help="endpoint radius (m) of corridor groups")
    p.add_argument("--corridor-frechet", type=float, default=12.0, help="Frechet (m) separating two corridors")
    p.add_argument("--corridor-min-dense", type=int, default=3, help="traces a dense corridor needs")
    add_constraint_args(p, "the first --model's recorded thresholds, else the defaults; docs/constraints.md")
    p.add_argument("--out", type=Path, default=Path("benchmark_results"), help="results folder")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    return p


def _scene_dirs(scenes: Path, split: str, split_file: Path | None, seed: int) -> list[Path]:
    from lightning_trav.data.training.splits import scene_split

    return scene_split(scenes, split, split_file=split_file, seed=seed)


def main(args: argparse.Namespace) -> int:
    """Run the benchmark from parsed arguments; prints the Markdown table."""
    from lightning_trav.benchmark.learned import LearnedCostmap, parse_model_spec

    if args.k < 1:
        raise InputError(f"--k {args.k}: need at least one candidate route")
    if args.snap_radius < 0:
        raise InputError(f"--snap-radius {args.snap_radius}: must be >= 0")
    methods = args.methods
    if methods is None:
        # priors: what the loss's LiDAR priors alone give, the row learning has to beat
        methods = (["learned"] if args.model else []) + ["geometric", "height", "uniform", "priors"]
    if args.tune_in_sample and "geometric_insample" not in methods:
        methods = [*methods, "geometric_insample"]
    if args.model and "learned" not in methods:
        methods = ["learned", *methods]  # a model given is a model to score
    if not methods and not args.costmap and not args.oracle_costmap:
        raise InputError("--methods: nothing to score (no built-in method and no --costmap)")
    if "learned" in methods and not args.model:
        raise InputError("--methods learned: needs --model PATH (.ckpt or .onnx)")
    learned = []
    if "learned" in methods:
        for spec in args.model:
            name, path = parse_model_spec(spec)
            learned.append(LearnedCostmap(path, name=name, tile=args.tile, calibrated=not args.no_calibration))
            learned[-1].load()  # a bad model fails now, not after the weight sweep
    externals = [parse_costmap_spec(s) for s in args.costmap]
    oracles = [parse_costmap_spec(s) for s in args.oracle_costmap]
    scene_dirs = _scene_dirs(args.scenes, args.split, args.split_file, args.seed)
    if not scene_dirs:
        raise InputError(f"{args.scenes}: split '{args.split}' holds no scenes (try --split all or a --split-file)")
    tune_dirs = []
    if "geometric" in methods:  # evaluated scenes among these are skipped by the tuning
        tune_root = args.tune_scenes or args.scenes
        tune_file = args.tune_split_file or (args.split_file if args.tune_scenes is None else None)
        tune_dirs = _scene_dirs(tune_root, args.tune_split, tune_file, args.seed)
    # One set of thresholds for every method (the same evidence for all); by default the first
    # model's own, so a model is scored with the constraints the robot will apply to it.
    base, source = Constraints(), "defaults"
    for lc in learned:
        if lc.constraints is not None:
            base, source = lc.constraints, f"model {lc.path}"
            break
    constraints = constraints_from_args(args, base)
    length_weight = args.length_weight if args.length_weight is not None else DEFAULTS.length_weight
    settings = PlannerSettings(k=args.k, mode=args.mode, length_weight=length_weight, lethal=args.lethal,
                               snap_radius_m=args.snap_radius, alt_cells=args.alt_cells)
    config = RunConfig(settings=settings, constraints=constraints, sweep_step=args.sweep_step, tune_k=args.tune_k,
                       figures=not args.no_figures, progress=not args.no_progress,
                       endpoint_radius_m=args.corridor_radius, corridor_frechet_m=args.corridor_frechet,
                       corridor_min_dense=args.corridor_min_dense, leg_m=args.leg_m, min_directness=args.min_directness,
                       tune_max_trajectories=args.tune_max_trajectories, length_weight_given=args.length_weight)
    run_info = {"scenes_root": str(args.scenes), "split": args.split, "tune_split": args.tune_split,
                "tune_scenes": str(args.tune_scenes or args.scenes), "tune_in_sample": bool(args.tune_in_sample),
                "split_file": str(args.split_file) if args.split_file else None, "seed": args.seed,
                "models": list(args.model), "costmaps": list(args.costmap),
                "oracle_costmaps": list(args.oracle_costmap), "constraints_base": source}
    # one run per results folder; written into a staging folder that replaces it only when complete
    out = args.out.resolve()
    with folder_lock(out.parent / f".{out.name}{LOCK_NAME}", args.out, "benchmark"):
        check_replaceable(out, "table.json")
        remove_stale_partials(out.parent, out.name)
        with staged_dir(out) as stage:
            result = run_benchmark(
                scene_dirs, stage, builtins=tuple(m for m in methods if m != "learned"), learned=learned,
                externals=externals, oracles=oracles, tune_dirs=tune_dirs, config=config, run_info=run_info,
            )
    from lightning_trav.benchmark.agreement import agreement_markdown
    from lightning_trav.benchmark.corridors import corridor_markdown
    from lightning_trav.benchmark.report import summary_markdown, weights_markdown

    print(summary_markdown(result.summary, result.best_baseline, title=f"Benchmark ({args.split} split)",
                           best_1=result.best_baseline_1, constraints=result.constraints))
    print(weights_markdown({"geometric": result.weights, "geometric_insample": result.weights_in_sample}))
    for name, cal in result.calibrations.items():
        gamma = cal.get("gamma", 1.0)
        print(f"{name}: C = {'1 - T' if gamma == 1.0 else f'(1 - T)^{gamma:g}'}, planned at length weight "
              f"{cal['length_weight_planned']:g}{'' if cal.get('tuned_on') else ' (uncalibrated)'}")
    for extra in (corridor_markdown(result.corridor_summary), agreement_markdown(result.agreement_summary)):
        if extra:
            print(extra)
    print(f"results written to {args.out}")
    return 0


def cli(argv: list[str] | None = None) -> int:
    """Score planned routes against human driving on held-out scenes, learned model vs baselines."""
    args = build_parser().parse_args(argv)
    return run_cli(lambda: main(args))


if __name__ == "__main__":
    sys.exit(cli())
