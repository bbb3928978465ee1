"""``python -m lightning_trav synth``: generate a synthetic world in the raw dataset layout."""

from __future__ import annotations

import argparse
import os

from lightning_trav import InputError
from lightning_trav.cli_errors import run_cli
from lightning_trav.synth.config import SynthConfig


def build_parser() -> argparse.ArgumentParser:
    """The synth argument parser."""
    p = argparse.ArgumentParser(
        prog="lightning_trav synth",
        description="Generate procedural scenes as raw files (geotiff/, pointcloud/, OSM/, trajectories/) "
        "plus their hidden truth (truth/, never an input).",
    )
    p.add_argument("--out", required=True, help="output folder (the RAW dataset root)")
    p.add_argument("--scenes", type=int, default=4, help="number of scenes (default 4)")
    p.add_argument("--seed", type=int, default=0, help="world seed; same seed, same world (default 0)")
    p.add_argument("--size-m", type=float, default=300.0, help="scene side in metres (default 300)")
    p.add_argument("--density", type=float, default=10.0,
                   help="LiDAR pulses per m^2; points are ~15%% more from multiple returns (default 10)")
    p.add_argument("--img-res", type=float, default=0.3, help="orthophoto resolution in metres (default 0.3)")
    p.add_argument("--unclassified", action="store_true",
                   help="write the point clouds with their classes erased (every point class 1, unassigned), "
                        "as a survey without a ground classification; truth/ keeps the true ground")
    p.add_argument("--workers", type=int, default=min(4, os.cpu_count() or 1),
                   help="parallel processes over scenes (default min(4, CPUs))")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def cli(argv: list[str] | None = None) -> int:
    """Generate a synthetic world: raw files in the dataset layout plus its hidden truth (exit 2 on bad input)."""
    args = build_parser().parse_args(argv)
    return run_cli(lambda: _run(args))


def _run(args: argparse.Namespace) -> int:
    from lightning_trav.synth.world import generate_world  # heavy imports after --help

    if args.workers < 1:
        raise InputError(f"--workers: must be >= 1, got {args.workers}")
    cfg = SynthConfig(n_scenes=args.scenes, seed=args.seed, size_m=args.size_m, density=args.density,
                      img_res=args.img_res, unclassified=args.unclassified).check()
    world = generate_world(cfg, args.out, workers=args.workers, progress=not args.quiet)
    t = world["totals"]
    print(f"synth: {t['scenes']} scenes ({t['area_km2']:.3f} km^2, {world['crs']}), seed {cfg.seed}, "
          f"{world['seconds']:.1f} s on {world['workers']} workers -> {args.out}")
    for s in world["scenes"]:
        print(f"  {s['id']}: {s['n_points']:,} points ({s['point_density']:.1f}/m^2), {s['n_traces']} traces "
              f"({s['n_vehicle_traces']} vehicle), {s['n_ways']} ways ({s['n_ways_mapped']} in OSM), "
              f"{s['n_trees']} trees, {s['seconds']:.1f} s")
    print(f"  inputs: {args.out}/{{geotiff,pointcloud,OSM,trajectories}}/; hidden truth: {args.out}/truth/ "
          "(world.json, <scene>_cost.tif, <scene>_dem.tif, <scene>_landcover.tif, <scene>_drivers.json)")
    return 0
