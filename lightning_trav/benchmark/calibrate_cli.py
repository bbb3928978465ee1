"""``lightning-trav calibrate``: tune a checkpoint's T-to-cost calibration on its training drives and record it.

Runs the model over the training split's scenes once, scores the grid of (gamma, length weight)
on their goal-directed drives (``benchmark/calibrate.py``), prints the grid and writes the winner
into the checkpoint (``checkpoint["calibration"]``, atomically). ``export`` carries it into the
ONNX metadata; the benchmark, onboard, replan and the ROS 2 node apply it.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from lightning_trav import InputError
from lightning_trav.cli.parsers import command_parser
from lightning_trav.cli_errors import run_cli
from lightning_trav.runtime.constraints import Constraints, add_constraint_args, constraints_from_args


def build_parser() -> argparse.ArgumentParser:
    """Argument parser of the calibrate command."""
    from lightning_trav.benchmark.calibrate import GAMMAS, LENGTH_WEIGHTS, MAX_DRIVES
    from lightning_trav.planning import DEFAULTS

    p = command_parser(
        "calibrate",
        description="Tune how a checkpoint's traversability T becomes planner cost, C = (1 - T)^gamma planned at a "
        "length weight, on the training split's drives (mean d_F@1 of the optimal route, as the benchmark tunes "
        "the geometric weights), and record it in the checkpoint for export, benchmark, onboard, replan and ros2.",
    )
    p.add_argument("--ckpt", required=True, type=Path, help="Lightning checkpoint (.ckpt) written by fit")
    p.add_argument("--scenes", type=Path, default=None,
                   help="prepared scenes folder (default: the one the checkpoint was trained on)")
    p.add_argument("--split", default="train", help="split whose drives tune the calibration (default train)")
    p.add_argument("--split-file", type=Path, default=None,
                   help="JSON split file (default: the checkpoint's, when --scenes is not given)")
    p.add_argument("--seed", type=int, default=None, help="split seed without a split file (default: the fit's)")
    p.add_argument("--gammas", type=float, nargs="+", default=list(GAMMAS), help="exponents gamma to try")
    p.add_argument("--length-weights", type=float, nargs="+", default=list(LENGTH_WEIGHTS),
                   help="planner length weights to try (the identity, gamma 1 at the planner default "
                   f"{DEFAULTS.length_weight:g}, is always tried first and kept on a tie)")
    p.add_argument("--max-trajectories", type=int, default=MAX_DRIVES,
                   help=f"drives planned on, drawn by seed (0: all; default {MAX_DRIVES}: the grid is small, and on "
                   "the route_quality world 30 drives picked another winner than all 116)")
    p.add_argument("--min-directness", type=float, default=0.5,
                   help="only goal-directed drives, as the benchmark (default 0.5)")
    p.add_argument("--snap-radius", type=float, default=DEFAULTS.snap_radius_m,
                   help=f"metres an endpoint may move to a traversable cell (default {DEFAULTS.snap_radius_m:g})")
    p.add_argument("--tile", type=int, default=None, help="inference tile (LiDAR cells)")
    add_constraint_args(p, "the checkpoint's recorded thresholds; docs/constraints.md")
    p.add_argument("--out", type=Path, default=None, help="write the calibrated checkpoint here (default: --ckpt)")
    p.add_argument("--dry-run", action="store_true", help="print the grid and the choice; write nothing")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    return p


def _tuning_scenes(args: argparse.Namespace, recorded: dict) -> tuple[Path, list[Path]]:
    """(root, scene folders) of the split the calibration is tuned on."""
    from lightning_trav.data.training.splits import scene_split

    root = args.scenes or (Path(recorded["scenes_root"]) if recorded.get("scenes_root") else None)
    if root is None:
        raise InputError(f"{args.ckpt}: the checkpoint records no training scenes; pass --scenes")
    split_file = args.split_file
    if split_file is None and args.scenes is None and recorded.get("split_file"):
        split_file = Path(recorded["split_file"])
    seed = args.seed if args.seed is not None else int(recorded.get("seed", 0))
    fractions = {k: float(recorded[k]) for k in ("val_fraction", "test_fraction") if k in recorded}
    dirs = scene_split(root, args.split, split_file=split_file, seed=seed, **fractions)
    if not dirs:
        raise InputError(f"{root}: split '{args.split}' holds no scenes to calibrate on")
    return root, dirs


def main(args: argparse.Namespace) -> int:
    """Tune and record; prints the grid of mean d_F@1 and the choice."""
    from lightning_trav.benchmark.baselines import SiteTrajectories
    from lightning_trav.benchmark.calibrate import calibration_grid, tune_calibration
    from lightning_trav.benchmark.learned import LearnedCostmap
    from lightning_trav.benchmark.runner import RunConfig, cap_trajectories, queries
    from lightning_trav.checkpoint_extras import training_split_of, write_calibration
    from lightning_trav.data.scene import load_scene
    from lightning_trav.models.network import _load_checkpoint
    from lightning_trav.planning import DEFAULTS, PlannerSettings
    from lightning_trav.runtime.constraints import constraint_masks

    if args.ckpt.suffix != ".ckpt":
        raise InputError(f"{args.ckpt}: --ckpt must be a Lightning checkpoint (.ckpt); calibrate before export")
    if args.max_trajectories < 0:
        raise InputError(f"--max-trajectories {args.max_trajectories}: must be >= 0")
    if args.snap_radius < 0:
        raise InputError(f"--snap-radius {args.snap_radius}: must be >= 0")
    if args.out is not None and args.out.is_dir():
        raise InputError(f"{args.out}: --out names a folder, not a checkpoint file")
    calibration_grid(args.gammas, args.length_weights, DEFAULTS.length_weight)  # a bad grid fails before inference
    model = LearnedCostmap(args.ckpt, tile=args.tile, calibrated=False)  # T as the model gives it
    model.load()  # a bad checkpoint fails before the scenes are read
    root, dirs = _tuning_scenes(args, training_split_of(_load_checkpoint(args.ckpt, trusted=False)))
    constraints = constraints_from_args(args, model.constraints or Constraints())
    config = RunConfig(min_directness=args.min_directness)
    t0 = time.perf_counter()
    data = []
    for d in dirs:
        scene = load_scene(d, with_rgb=True)
        q = queries(scene, config)
        if q:
            data.append(SiteTrajectories(scene.scene_id, model.traversability(scene)[None], scene.grid, q,
                                         constraint_masks(scene.rasters, constraints, str(scene.path))))
    data = cap_trajectories(data, args.max_trajectories)
    t_inf = time.perf_counter() - t0
    settings = PlannerSettings(k=1, mode="exact", snap_radius_m=args.snap_radius)
    tuned_on = f"{root} split {args.split} ({len(dirs)} scenes)"
    result = tune_calibration(data, settings, gammas=args.gammas, length_weights=args.length_weights,
                              tuned_on=tuned_on, progress=not args.no_progress)
    cal = result.calibration
    dropped = f" ({result.n_unplannable} more planned by no candidate, left out)" if result.n_unplannable else ""
    print(f"calibrate {args.ckpt}: {result.n_trajectories} drives{dropped} of {len(data)} scenes ({tuned_on}); "
          f"inference {t_inf:.1f} s, {len(result.grid)} candidates {time.perf_counter() - t0 - t_inf:.1f} s")
    print("mean d_F@1 (m) of the optimal route per candidate:")
    print(result.table())
    print(f"chosen: {cal.describe()}: mean d_F@1 {cal.mean_d_frechet_m:.2f} m "
          f"(C = 1 - T at length weight {settings.length_weight:g}: {cal.identity_d_frechet_m:.2f} m)")
    if args.dry_run:
        print("dry run: nothing written")
        return 0
    dest = write_calibration(args.ckpt, cal, args.out)
    print(f"wrote the calibration into {dest}")
    return 0


def cli(argv: list[str] | None = None) -> int:
    """Tune a checkpoint's T-to-cost calibration for the planner on its training drives."""
    args = build_parser().parse_args(argv)
    return run_cli(lambda: main(args))


if __name__ == "__main__":
    sys.exit(cli())
