"""The `prepare` command line: flags -> ``PrepareConfig``, the run, its summary on stdout and errors on stderr."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from lightning_trav import InputError
from lightning_trav.cli.parsers import command_parser
from lightning_trav.data.ground.model import DEFAULT_FOOTPRINT_M
from lightning_trav.data.prepare.config import MAX_SCENE_CELLS, MIN_IMAGERY_COVER, MODALITIES, PrepareConfig
from lightning_trav.data.prepare.pipeline import __doc__ as PREPARE_DOC
from lightning_trav.data.prepare.pipeline import prepare
from lightning_trav.data.prepare.sites import DEFAULT_SITE_RADIUS_KM
from lightning_trav.data.raw.lidar import MIN_POINTS_PER_CELL
from lightning_trav.data.raw.lidar_raster import MIN_CELL_POINTS


def _parse_require(text: str) -> tuple[str, ...]:
    mods = tuple(m.strip().lower() for m in text.split(",") if m.strip())
    alias = {"pointcloud": "lidar", "geotiff": "imagery", "trajectories": "traces", "gps": "traces"}
    return tuple(alias.get(m, m) for m in mods)


def _parse_kv(items: list[str]) -> dict:
    out = {}
    for it in items:
        if "=" not in it:
            raise InputError(f"--trace-filter: expected KEY=VALUE, got {it!r}")
        k, v = it.split("=", 1)
        try:
            out[k.strip()] = json.loads(v)
        except json.JSONDecodeError:
            out[k.strip()] = v
    return out


def build_parser() -> argparse.ArgumentParser:
    """Argparse for `prepare`."""
    p = command_parser("prepare", description=PREPARE_DOC.splitlines()[0])
    p.add_argument("--raw", required=True, type=Path, help="raw folder: pointcloud/ geotiff/ OSM/ trajectories/")
    p.add_argument("--out", required=True, type=Path, help="scenes root (one folder per scene + index.json)")
    p.add_argument("--workers", type=int, default=1, help="scenes prepared in parallel (processes)")
    p.add_argument("--require", default=",".join(MODALITIES),
                   help="modalities a stem needs to become a scene (lidar always); others optional")
    p.add_argument("--lidar-crs", default=None,
                   help="CRS of the point clouds (EPSG:2992, WKT...), overrides the header")
    p.add_argument("--g-res", type=float, default=None, help="LiDAR cell size in metres (default: from point density)")
    p.add_argument("--min-points", type=int, default=MIN_POINTS_PER_CELL,
                   help="G_res rule: expected LiDAR points per cell (default 15)")
    p.add_argument("--min-cell-points", type=int, default=MIN_CELL_POINTS,
                   help="points a cell needs to be valid (default 5)")
    p.add_argument("--img-res", type=float, default=None, help="imagery resolution in metres (default: the source's)")
    p.add_argument("--min-imagery-cover", type=float, default=MIN_IMAGERY_COVER,
                   help="share of the LiDAR extent the imagery must cover (default 0.75)")
    p.add_argument("--seed", type=int, default=0, help="seed of the trajectory augmentation")
    p.add_argument("--max-cells", type=int, default=MAX_SCENE_CELLS,
                   help=f"largest scene raster in cells or imagery pixels (default {MAX_SCENE_CELLS:.0e})")
    p.add_argument("--trace-filter", action="append", default=[], metavar="KEY=VALUE",
                   help="override a TraceFilterConfig threshold, e.g. min_vehicle_speed=2.5 (repeatable)")
    p.add_argument("--sites", type=Path, default=None, metavar="FILE",
                   help="scene stem -> site: CSV 'stem,site' rows or JSON {stem: site} "
                        "(default: cluster scene centres)")
    p.add_argument("--site-radius-km", type=float, default=DEFAULT_SITE_RADIUS_KM,
                   help="without --sites: scenes whose centres lie within this distance are one site (default 20)")
    p.add_argument("--ground-footprint", type=float, default=DEFAULT_FOOTPRINT_M, metavar="M",
                   help=f"vehicle footprint (m): the baseline of ground_slope.tif (default {DEFAULT_FOOTPRINT_M:g})")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def _run(args: argparse.Namespace) -> int:
    cfg = PrepareConfig(
        require=_parse_require(args.require), lidar_crs=args.lidar_crs, g_res=args.g_res,
        min_points=args.min_points, min_cell_points=args.min_cell_points, img_res=args.img_res,
        min_imagery_cover=args.min_imagery_cover, seed=args.seed, trace_filter=_parse_kv(args.trace_filter),
        max_cells=args.max_cells, sites_file=args.sites, site_radius_km=args.site_radius_km,
        ground_footprint_m=args.ground_footprint,
    )
    res = prepare(args.raw, args.out, cfg, workers=args.workers, progress=not args.no_progress)
    for m in res.metas:
        for w in m.extra.get("warnings", []):
            if m.scene_id not in res.skipped_done:
                print(f"warning: {w}", file=sys.stderr)
    for stem, missing in res.left_out.items():
        print(f"note: {stem}: skipped, no {', '.join(missing)}", file=sys.stderr)
    t = res.totals
    share = "n/a" if t["share_outside_osm"] is None else f"{100 * t['share_outside_osm']:.1f} %"
    print(f"prepared {t['scenes']} scenes ({len(res.skipped_done)} already done, {t['labeled']} labeled) "
          f"in {args.out}: {t['area_km2']:.3f} km2 of valid cells, {t['km_driven']:.2f} km of kept driving, "
          f"{t['trajectories']} trajectories, {share} of driving outside the 5 m OSM buffer")
    for m in res.metas:
        print(f"  {m.scene_id}: {m.grid['width']}x{m.grid['height']} cells at G_res {m.g_res:.4f} m, "
              f"imagery x{m.img_factor} ({m.img_res:.4f} m), {m.point_density:.2f} pts/m2, "
              f"{m.n_trajectories} trajectories")
    if len(res.index) != len(res.metas):
        print(f"index.json lists {len(res.index)} scenes in {args.out}", file=sys.stderr)
    for err in res.errors.values():
        print(f"error: {err}", file=sys.stderr)
    for sid, tb in res.bugs.items():
        print(f"bug: scene {sid} failed with an unexpected exception (please report it):\n{tb}", file=sys.stderr)
    return 1 if res.bugs else 2 if res.errors else 0


def cli(argv: list[str] | None = None) -> int:
    """Turn raw files into co-registered scenes (one per stem) with index.json and dataset totals.

    Returns the exit code: 0, 2 on bad input, 1 on a bug in a scene.
    """
    from lightning_trav.cli_errors import run_cli

    args = build_parser().parse_args(argv)
    return run_cli(lambda: _run(args))


if __name__ == "__main__":
    raise SystemExit(cli())
