"""Onboard planning: ONNX model over the whole scene -> costmap -> K distinct routes -> waypoints.

``lightning-trav onboard --model model.onnx --scene SCENE --goal LAT,LON --out DIR``

* ``SCENE`` is a PREPARED scene folder (``python -m lightning_trav prepare`` turns raw LAZ +
  orthophoto + OSM into one); the same rasters and channel order as training, read with
  ``lightning_trav.data.scene.load_scene``.
* Goal: ``--goal LAT,LON`` / ``--goal-utm E,N``; when omitted, the end of the scene's longest
  recorded trajectory (and, unless ``--start`` is given, its start: the human's own mission).
* Start: ``--start LAT,LON`` / ``--start-utm E,N``; when omitted (with a goal given), the scene
  centre. Start and goal on lethal terrain are snapped to the nearest traversable cell within
  ``--snap-radius`` metres; beyond it, an error.
* Inference is tiled (``lightning_trav.inference.tiled_predict``) at the model's tile unless
  ``--tile`` says otherwise; cost C = 1 - T, or (1 - T)^gamma planned at the length weight of
  the calibration the model's metadata records (``lightning-trav calibrate``;
  ``--length-weight`` overrides its length weight, ``--no-calibration`` ignores it), under the hard constraints
  (``lightning_trav.runtime.constraints``: the thresholds in the model's metadata, the defaults
  for a model that records none, each overridable by a flag; docs/constraints.md), exactly as
  the benchmark builds it; routes from the shared planner (``lightning_trav.planning.plan_routes``).
* Writes into DIR (each file atomically, all only after planning succeeded): ``route.geojson``
  (lon/lat: every alternative + the chosen route's waypoints), ``route.gpx`` (every alternative as its
  own route, elevation from the height raster), ``route.csv`` (UTM
  easting/northing at full precision, zone, EPSG), ``costmap.tif`` (float32) and
  ``costmap_nav2.tif`` (uint8 nav2 coding: 254 lethal, 255 unknown, from the constraints),
  ``routes.png``, ``summary.json`` (with the constraints applied and where they came from).
* ``--jsonl`` then serves replanning messages on stdin/stdout (see ``deploy.replan``) on the
  same costmap, without running the network again; the human-readable report goes to stderr.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import numpy as np
from lightning_trav_deploy.imagery import imagery_at_scale
from lightning_trav_deploy.nav2_map import MapFrame, map_frame_for, write_nav2_map
from lightning_trav_deploy.replan import serve
from lightning_trav_deploy.replanner import DEFAULT_SPACING_M, Replanner, Route, check_projected, position_to_cell
from lightning_trav_deploy.waypoints import (
    elevation_at,
    utm_crs_of,
    write_gpx,
    write_routes_geojson,
    write_waypoints_csv,
)

import lightning_trav
from lightning_trav import InputError
from lightning_trav.cli.pair_args import join_pair_values, parse_pair
from lightning_trav.cli.parsers import command_parser
from lightning_trav.cli_errors import run_cli
from lightning_trav.data.channels import build_lidar_stack, check_lidar_channels, missing_channels
from lightning_trav.data.prepare.workers import terminate_on_sigterm
from lightning_trav.data.scene import Scene, load_scene
from lightning_trav.geo.crs import linear_unit_to_metres
from lightning_trav.geo.raster_io import atomic_path
from lightning_trav.inference import tiled_predict
from lightning_trav.output_dirs import remove_stale_partials, scratch_dir
from lightning_trav.planning import DEFAULTS, MODES
from lightning_trav.runtime.calibration import IDENTITY, Calibration
from lightning_trav.runtime.constraints import (
    Constraints,
    add_constraint_args,
    constraints_from_args,
    learned_planner_cost,
)
from lightning_trav.runtime.costmap_io import CALIBRATION_TAG, write_costmaps
from lightning_trav.runtime.session import MAP_OUTPUTS, ModelSession
from lightning_trav.runtime.tiling import tile_and_overlap

STAGING = "staging"  # staging folders are OUT/.staging.partial-<pid>-<random>

RES_TOLERANCE = 0.01  # relative margin around the trained cell sizes


def check_scene_matches(scene: Scene, session: ModelSession, allow_res_mismatch: bool = False) -> None:
    """InputError when the scene's grid or channels do not match the model's metadata.

    A cell size outside the training G_res range (``g_res_range``, else ``g_res``; 1 % margin) is
    an error unless ``allow_res_mismatch`` (then a warning): the model then sees terrain at a
    scale it was not trained for.
    """
    m = session.meta
    try:
        check_lidar_channels(m.lidar_channels, f"{session.path}: model LiDAR channels")
    except InputError as exc:
        raise InputError(f"{exc} (this build reads no others)") from None
    missing_channels(list(scene.rasters), m.lidar_channels, str(scene.path))
    g_res_m = scene.grid.res * linear_unit_to_metres(scene.grid.crs)
    lo, hi = m.g_res_range if m.g_res_range else (m.g_res, m.g_res)
    if lo is not None and not (lo * (1 - RES_TOLERANCE) <= g_res_m <= hi * (1 + RES_TOLERANCE)):
        trained = f"{lo:.3f}-{hi:.3f} m" if hi > lo else f"{lo:.3f} m"
        msg = f"{scene.path}: scene cell size {g_res_m:.3f} m is outside the model's training G_res {trained}"
        if not allow_res_mismatch:
            raise InputError(msg + " (pass --allow-res-mismatch to run anyway)")
        print(f"warning: {msg}; running anyway (--allow-res-mismatch)", file=sys.stderr)


def trajectory_endpoints(scene: Scene) -> tuple[tuple[int, int], tuple[int, int]]:
    """(start, goal) cells of the scene's longest recorded trajectory: the default mission.

    It lets the planned route be compared with how a human drove it.
    """
    trajs = [t for t in scene.trajectories if len(t["xy"]) >= 2]
    if not trajs:
        raise InputError(f"{scene.path}: no --goal given and the scene has no trajectories to take one from")
    xy = max(trajs, key=lambda t: float(t.get("length_m") or 0.0))["xy"]
    cells = []
    for x, y in (xy[0], xy[-1]):
        r, c = scene.grid.world_to_cell(x, y)
        cells.append((int(np.clip(r, 0, scene.grid.height - 1)), int(np.clip(c, 0, scene.grid.width - 1))))
    return cells[0], cells[1]


def predict_scene(session: ModelSession, scene: Scene, tile: int | None, overlap: int | None, progress: bool = True,
                  allow_res_mismatch: bool = False) -> np.ndarray:
    """Traversability (H, W) of a whole scene by tiled onnxruntime inference."""
    m = session.meta
    check_scene_matches(scene, session, allow_res_mismatch)
    image = imagery_at_scale(scene.rgb, scene.meta.img_factor, m.image_scale, str(scene.path))
    lidar = build_lidar_stack(scene.rasters, scene.meta.height_offset, m.lidar_channels, str(scene.path))
    t, ov = tile_and_overlap(m.tile, m.fixed_tile, tile, overlap, str(session.path))
    return tiled_predict(session.traversability, image, lidar, m.image_scale, tile=t, overlap=ov,
                         fixed_tile=m.fixed_tile, multiple=m.multiple, progress=progress)


def model_constraints(session: ModelSession, args: argparse.Namespace | None = None) -> tuple[Constraints, str]:
    """The hard-constraint thresholds to apply and where they came from.

    The model's metadata (the defaults for a model that records none), with the constraint
    flags in ``args`` over them.
    """
    recorded = session.meta.constraints
    base = Constraints.from_dict(recorded, f"{session.path}: metadata constraints") if recorded else Constraints()
    source = "model metadata" if recorded else "defaults (the model records none)"
    if args is None:
        return base, source
    c = constraints_from_args(args, base)
    return c, source if c == base else f"{source}, overridden by flags"


def model_calibration(session: ModelSession, args: argparse.Namespace | None = None) -> tuple[Calibration, str]:
    """The T-to-cost calibration to apply and where it came from: the model's metadata, unless ``--no-calibration``."""
    if args is not None and getattr(args, "no_calibration", False):
        return IDENTITY, "none (--no-calibration)"
    recorded = session.meta.calibration
    if not recorded:
        return IDENTITY, "none (the model records none)"
    return Calibration.from_dict(recorded, f"{session.path}: metadata calibration"), "model metadata"


def planner_length_weight(calibration: Calibration, given: float | None) -> float:
    """The length weight to plan at: the flag's, else the calibration's, else the planner default."""
    return calibration.planner_length_weight(DEFAULTS.length_weight, given)


def scene_cost(session: ModelSession, scene: Scene, constraints: Constraints, tile: int | None = None,
               overlap: int | None = None, progress: bool = False, allow_res_mismatch: bool = False,
               calibration: Calibration | None = None) -> np.ndarray:
    """The planner's cost of a scene: calibrated 1 - T of the model under the hard constraints (float64)."""
    trav = predict_scene(session, scene, tile, overlap, progress=progress, allow_res_mismatch=allow_res_mismatch)
    # float64 like the benchmark's learned costmap, so both plan on the same values (the float32
    # GeoTIFF rounds cells with T < 6e-8 to 1.0 = lethal; a robot reading it sees them as such).
    return learned_planner_cost(trav, scene.rasters, constraints, str(scene.path), calibration)


def render_png(path: Path, scene: Scene, cost: np.ndarray, routes: list[Route], start, goal) -> Path:
    """PNG: the routes over the imagery (left) and over the costmap (right)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    h, w = cost.shape
    rgb = scene.rgb
    step = max(1, int(np.ceil(max(rgb.shape[1:]) / 1600)))
    img = np.moveaxis(rgb[:, ::step, ::step], 0, -1)
    cstep = max(1, int(np.ceil(max(h, w) / 1600)))
    fig, axes = plt.subplots(1, 2, figsize=(14, 7 * h / max(w, 1) + 0.8), dpi=110)
    axes[0].imshow(img, extent=(0, w, h, 0))
    im = axes[1].imshow(cost[::cstep, ::cstep], extent=(0, w, h, 0), cmap="magma", vmin=0, vmax=1)
    fig.colorbar(im, ax=axes[1], fraction=0.046, label="cost C = 1 - T")
    colors = ["#00e5ff", "#ffd400", "#ff4fd8", "#7cff4f", "#ff8c00", "#ffffff"]
    for ax, title in zip(axes, ("routes over imagery", "routes over costmap")):
        for r in reversed(routes):
            ax.plot(r.cells[:, 1] + 0.5, r.cells[:, 0] + 0.5, color=colors[r.rank % len(colors)],
                    lw=2.6 if r.rank == 0 else 1.4, label=f"#{r.rank} {r.length_m:.0f} m, mean C {r.mean_cost:.3f}")
        ax.plot(start[1] + 0.5, start[0] + 0.5, "o", color="lime", mec="k", ms=8)
        ax.plot(goal[1] + 0.5, goal[0] + 0.5, "*", color="red", mec="k", ms=13)
        ax.set_title(title)
        ax.set_xlim(0, w)
        ax.set_ylim(h, 0)
        ax.set_xticks([])
        ax.set_yticks([])
    handles, labels = axes[0].get_legend_handles_labels()
    axes[0].legend(handles[::-1], labels[::-1], loc="lower left", fontsize=8, framealpha=0.8)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return path


@contextlib.contextmanager
def staged_outputs(out: Path) -> Iterator[Path]:
    """A hidden folder inside ``out`` to write into, moved into ``out`` only on success.

    Its files move into ``out`` only if the block succeeds (so a failure never leaves a partial
    set), readable per the umask. The folder (``.staging.partial-<pid>-...``) is removed on any
    exit, SIGTERM included (``cli``); one a SIGKILL left behind, by the next run into ``out``.
    """
    remove_stale_partials(out, STAGING)  # left by killed runs (SIGKILL); a live run's are kept
    with scratch_dir(out, STAGING) as stage:
        yield stage
        umask = os.umask(0)
        os.umask(umask)
        for f in sorted(stage.iterdir()):
            os.chmod(f, 0o666 & ~umask)  # mkstemp made them 0600
            os.replace(f, out / f.name)


def write_outputs(stage: Path, args: argparse.Namespace, scene: Scene, session: ModelSession, cost: np.ndarray,
                  planner: Replanner, routes: list[Route], start_cell, goal_cell, t_inf: float, t_plan: float,
                  frame: MapFrame | None = None, constraints: tuple[Constraints, str] | None = None,
                  calibration: tuple[Calibration, str] | None = None) -> None:
    """Every output file of one onboard run into ``stage``.

    The Nav2 codes come from the constrained cost itself: lethal cells (cost 1) are 254 / 100,
    unknown ones (NaN) 255 / -1, so the maps say exactly what the planner refuses.
    """
    chosen = routes[0].waypoints
    inscribed = args.inscribed_radius / planner.res_m
    c, c_source = constraints or (Constraints(), "defaults")
    cal, cal_source = calibration or (IDENTITY, "none")
    # replan and the ROS node read the length weight to plan this (already calibrated) cost at from the tag
    planned = replace(cal, length_weight=planner.settings.length_weight)
    tags = {"model": Path(args.model).name, "config_hash": session.meta.training_config_hash,
            "constraints": json.dumps(c.to_dict()), CALIBRATION_TAG: json.dumps(planned.to_dict())}
    if cal.gamma != 1.0:
        tags["encoding"] = f"cost in [0,1], C = (1 - traversability)^{cal.gamma:g} (tag calibration); NaN unknown"
    write_costmaps(stage, cost, scene.grid, lethal=planner.lethal, inscribed_cells=inscribed, tags=tags)
    if frame is not None:
        write_nav2_map(stage, cost, scene.grid, frame, lethal=planner.lethal)
    geo_routes = [
        {"rank": r.rank, **r.summary(), "lonlat": np.stack([r.waypoints.lon, r.waypoints.lat], 1)} for r in routes
    ]
    write_routes_geojson(stage / "route.geojson", geo_routes, chosen)
    height = scene.rasters["height"]
    write_gpx(stage / "route.gpx", [r.waypoints for r in routes], [f"{scene.scene_id} route {r.rank}" for r in routes],
              descriptions=[f"length {r.length_m:.1f} m, mean cost {r.mean_cost:.4f}" for r in routes],
              elevations=[elevation_at(r.waypoints, scene.grid, height) for r in routes])
    write_waypoints_csv(stage / "route.csv", chosen)
    if not args.no_png:
        render_png(stage / "routes.png", scene, cost, routes, start_cell, goal_cell)
    summary = {
        "scene": scene.scene_id, "model": str(args.model), "config_hash": session.meta.training_config_hash,
        "version": lightning_trav.__version__, "utm_epsg": chosen.epsg, "utm_zone": chosen.zone,
        "start_cell": [int(v) for v in start_cell], "goal_cell": [int(v) for v in goal_cell],
        "inference_s": round(t_inf, 3), "planning_s": round(t_plan, 3), "routes": [r.summary() for r in routes],
        "constraints": c.to_dict(), "constraints_source": c_source, "planner": planner.settings.to_dict(),
        "calibration": cal.to_dict(), "calibration_source": cal_source,
        "lethal_cells": int(np.count_nonzero(cost >= planner.lethal)), "unknown_cells": int(np.isnan(cost).sum()),
    }
    if frame is not None:
        summary["map_frame"] = {**frame.to_dict(), "nav2_map": "map.yaml"}
    (stage / "summary.json").write_text(json.dumps(summary, indent=2))


PAIR_OPTIONS = ("--goal", "--goal-utm", "--start", "--start-utm", "--map-origin-utm")  # values "A,B"


def build_parser() -> argparse.ArgumentParser:
    """Argument parser of the onboard CLI."""
    ap = command_parser(
        "onboard", description="Plan routes onboard with an exported ONNX model."
    )
    ap.add_argument("--model", required=True, help="ONNX file written by `lightning-trav export`")
    ap.add_argument("--scene", required=True, help="prepared scene folder (output of `prepare`)")
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--goal", help="goal as LAT,LON (WGS84); default: end of the scene's longest recorded trajectory")
    g.add_argument("--goal-utm", help="goal as EASTING,NORTHING in the scene's UTM zone")
    s = ap.add_mutually_exclusive_group()
    s.add_argument(
        "--start", help="start as LAT,LON (default: scene centre, or the trajectory's start with the default goal)"
    )
    s.add_argument("--start-utm", help="start as EASTING,NORTHING in the scene's UTM zone")
    ap.add_argument("--out", required=True, help="output folder")
    ap.add_argument("--k", type=int, default=DEFAULTS.k, help="number of distinct alternatives")
    ap.add_argument("--mode", choices=MODES, default=DEFAULTS.mode)
    ap.add_argument("--length-weight", type=float, default=None,
                    help="planner length term per cell (default: the model's calibrated one, else "
                    f"{DEFAULTS.length_weight:g})")
    ap.add_argument("--no-calibration", action="store_true",
                    help="plan on C = 1 - T, ignoring the T-to-cost calibration the model records")
    ap.add_argument("--spacing", type=float, default=DEFAULT_SPACING_M, help="waypoint spacing (m)")
    ap.add_argument("--tile", type=int, default=None, help="inference tile in LiDAR cells (default: model's)")
    ap.add_argument("--overlap", type=int, default=None, help="tile overlap in cells (default: min(64, tile/4))")
    ap.add_argument("--snap-radius", type=float, default=DEFAULTS.snap_radius_m,
                    help="max snap of start/goal off lethal cells (m)")
    ap.add_argument("--map-origin-utm", help="EASTING,NORTHING of the Nav2 map frame's origin (default: the "
                    "costmap's lower-left corner)")
    ap.add_argument("--inscribed-radius", type=float, default=0.0, help="robot inscribed radius (m) for nav2 code 253")
    ap.add_argument("--threads", type=int, default=None, help="onnxruntime intra-op threads (default: all cores)")
    ap.add_argument("--allow-res-mismatch", action="store_true",
                    help="run on a scene whose cell size differs from the model's training G_res (warning only)")
    add_constraint_args(ap, "the model's metadata; docs/constraints.md")
    ap.add_argument("--no-png", action="store_true", help="skip the PNG")
    ap.add_argument("--jsonl", action="store_true", help="then serve replanning messages on stdin/stdout")
    return ap


def nav2_frame(scene: Scene, origin_text: str | None) -> MapFrame | None:
    """The Nav2 map frame of a UTM scene (None, with a warning, for another CRS unless an origin was asked for)."""
    origin = parse_pair(origin_text, "--map-origin-utm") if origin_text else None
    try:
        return map_frame_for(scene.grid, origin)
    except InputError as exc:
        if origin is not None:
            raise
        print(f"warning: no Nav2 map.yaml: {exc}", file=sys.stderr)
        return None


def run(args: argparse.Namespace) -> int:
    """The onboard pipeline; raises InputError on bad input before any file is written."""
    log = sys.stderr if args.jsonl else sys.stdout
    if args.k < 1 or args.spacing <= 0:
        raise InputError(f"arguments: --k must be >= 1 and --spacing > 0 (got {args.k}, {args.spacing})")
    out = Path(args.out)
    if out.exists() and not out.is_dir():  # found now, not after the (long) inference
        raise InputError(f"{out}: --out exists and is not a folder")
    # The map needs T only: the goal branch (path_logits) would cost 19 % more per tile.
    session = ModelSession(args.model, intra_threads=args.threads, outputs=MAP_OUTPUTS)
    scene = load_scene(args.scene)
    check_projected(scene.grid, str(args.scene))
    # Positions are checked before the (long) inference: a goal off the map fails at once.
    utm = utm_crs_of(scene.grid)
    start_cell = None
    if args.goal or args.goal_utm:
        goal_xy = parse_pair(args.goal, "--goal")[::-1] if args.goal else parse_pair(args.goal_utm, "--goal-utm")
        goal_cell = position_to_cell(scene.grid, utm, *goal_xy, lonlat=bool(args.goal), what="goal")
    else:
        start_cell, goal_cell = trajectory_endpoints(scene)
    if args.start or args.start_utm:
        start_xy = parse_pair(args.start, "--start")[::-1] if args.start else parse_pair(args.start_utm, "--start-utm")
        start_cell = position_to_cell(scene.grid, utm, *start_xy, lonlat=bool(args.start), what="pose")
    elif start_cell is None:
        start_cell = (scene.grid.height // 2, scene.grid.width // 2)
    frame = nav2_frame(scene, args.map_origin_utm)

    constraints = model_constraints(session, args)
    calibration = model_calibration(session, args)
    t0 = time.perf_counter()
    cost = scene_cost(session, scene, constraints[0], args.tile, args.overlap, progress=not args.jsonl,
                      allow_res_mismatch=args.allow_res_mismatch, calibration=calibration[0])
    t_inf = time.perf_counter() - t0

    planner = Replanner(
        cost, scene.grid, utm_crs=utm, k=args.k, mode=args.mode, spacing_m=args.spacing, snap_radius_m=args.snap_radius,
        length_weight=planner_length_weight(calibration[0], args.length_weight),
    )
    planner.set_goal_cell(goal_cell)
    planner.set_pose_cell(start_cell)
    t1 = time.perf_counter()
    routes = planner.plan()
    t_plan = time.perf_counter() - t1
    start_cell, goal_cell = tuple(routes[0].cells[0]), tuple(routes[0].cells[-1])

    out.mkdir(parents=True, exist_ok=True)
    with staged_outputs(out) as stage:
        write_outputs(stage, args, scene, session, cost, planner, routes, start_cell, goal_cell, t_inf, t_plan, frame,
                      constraints, calibration)
    chosen = routes[0].waypoints

    print(f"scene {scene.scene_id}: {scene.grid.width}x{scene.grid.height} cells at {planner.res_m:.2f} m; "
          f"inference {t_inf:.2f} s, planning {t_plan:.2f} s", file=log)
    print(f"{'route':>5} {'length_m':>10} {'mean_cost':>10} {'cost_per_m':>11} {'waypoints':>9}", file=log)
    for r in routes:
        print(
            f"{r.rank:>5} {r.length_m:>10.1f} {r.mean_cost:>10.4f} {r.cost_per_m:>11.4f} {len(r.waypoints):>9}",
            file=log,
        )
    print(f"wrote {out}/route.geojson, route.gpx, route.csv (UTM {chosen.zone}, EPSG:{chosen.epsg}), costmap.tif, "
          f"costmap_nav2.tif{'' if frame is None else ', map.yaml + map.pgm (Nav2)'}"
          f"{'' if args.no_png else ', routes.png'}, summary.json", file=log)
    if args.jsonl:
        return serve(planner, sys.stdin, sys.stdout)
    return 0


def cli(argv: list[str] | None = None) -> int:
    """Plan K routes on a prepared scene with an ONNX model: waypoints, costmaps, a Nav2 map (no torch)."""
    argv = sys.argv[1:] if argv is None else argv
    args = build_parser().parse_args(join_pair_values(argv, PAIR_OPTIONS))  # --goal -33.8,151.2 is a value
    with terminate_on_sigterm():  # SIGTERM unwinds like an error: the staging folder is removed
        return run_cli(lambda: run(args))


if __name__ == "__main__":
    sys.exit(cli())
