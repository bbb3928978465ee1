"""Orchestration: build each scene's world, drive it, render and survey it, write the raw layout.

Each scene's content depends only on (seed, scene index): the stages draw from independent
child streams of ``SeedSequence([seed, index])``, so results do not depend on ``--workers``
and changing one stage's use of randomness leaves the others' output unchanged.
"""

from __future__ import annotations

import datetime as dt
import multiprocessing as mp
import sys
import time
from pathlib import Path

import numpy as np
import shapely
from rasterio.crs import CRS
from scipy.ndimage import gaussian_filter
from tqdm import tqdm

from lightning_trav import InputError, __version__
from lightning_trav.geo.crs import from_wgs84, to_wgs84, utm_crs_for
from lightning_trav.geo.grid import SceneGrid
from lightning_trav.geo.polyline import polyline_length
from lightning_trav.geo.raster_io import write_geotiff
from lightning_trav.synth.config import MODALITY_DIRS, TRUTH_DIR, SynthConfig, scene_id
from lightning_trav.synth.cost import stem_density, stem_mask, surface_cost, true_cost
from lightning_trav.synth.drivers import RoutePlanner
from lightning_trav.synth.geometry import (
    block_max,
    block_mean,
    sample_bilinear,
)
from lightning_trav.synth.hydro import carve_ditches, make_water, ring_mask
from lightning_trav.synth.lidar_sim import simulate
from lightning_trav.synth.motion import drive
from lightning_trav.synth.render import Sun, render_rgb
from lightning_trav.synth.terrain import base_height, carve_pits
from lightning_trav.synth.tracks import build_road_network, coarse_slope, way_rasters
from lightning_trav.synth.vegetation import TCONIFER, grow, stamp_crowns
from lightning_trav.synth.writers import (
    iso_times,
    write_gpkg,
    write_gpx,
    write_json,
    write_kml,
    write_laz,
)

STAGES = ("terrain", "water", "tracks", "ditches", "pits", "vegetation", "drivers", "motion", "render", "lidar", "osm")
REFLECTANCE = {"road": 0.62, "grade1": 0.58, "grade2": 0.54, "grade3": 0.5, "grade4": 0.46, "grade5": 0.42,
               "path": 0.44}
ANTENNA_M = 1.5  # GPS antenna above ground
SURVEY_DATE = dt.date(2023, 6, 14)
ALIGN_M = 60.0
UNASSIGNED = 1  # ASPRS "processed, unclassified": what --unclassified writes for every point
# truth/<scene>_landcover.tif codes (truth grid): what lies over most of each cell
OPEN, CANOPY, WATER_COVER, SHRUB, CANOPY_EDGE = 0, 1, 2, 3, 4
LANDCOVER_MEANING = ("0 open ground or grass, 1 under tree canopy (> 2 m crowns over >= half the cell), 2 water, "
                     "3 shrubs, 4 canopy edge (crowns over part of the cell)")


def layout_crs(cfg: SynthConfig) -> CRS:
    """The world's projected CRS (NAD83 / UTM zone of the layout origin)."""
    return utm_crs_for(cfg.lon0, cfg.lat0)


def scene_grid(cfg: SynthConfig, index: int, res: float) -> SceneGrid:
    """Grid of scene ``index`` at ``res``: scenes on a square layout with ``gap_m`` between them."""
    crs = layout_crs(cfg)
    ex, ny = from_wgs84(crs, np.array([cfg.lon0]), np.array([cfg.lat0]))
    # Corners on multiples of 60 m: the grids `prepare` picks (G_res 0.3, 0.5, 1, 1.2, 1.25, 1.5,
    # 2 m ...) then start exactly at the scene edge instead of straddling it.
    x00, y00 = float(np.floor(ex[0] / ALIGN_M) * ALIGN_M), float(np.floor(ny[0] / ALIGN_M) * ALIGN_M)
    cols = int(np.ceil(np.sqrt(cfg.n_scenes)))
    r, c = divmod(index, cols)
    pitch = float(np.ceil((cfg.size_m + cfg.gap_m) / ALIGN_M) * ALIGN_M)
    n = round(cfg.size_m / res)
    return SceneGrid(crs, x00 + c * pitch, y00 + cfg.size_m + r * pitch, res, n, n)


def _stage_rngs(cfg: SynthConfig, index: int) -> dict[str, np.random.Generator]:
    seqs = np.random.SeedSequence([cfg.seed, index]).spawn(len(STAGES))
    return {name: np.random.default_rng(s) for name, s in zip(STAGES, seqs)}


def build_world(cfg: SynthConfig, index: int) -> dict:
    """All fields and features of scene ``index`` (local metres: x east, y south of the top-left)."""
    rng = _stage_rngs(cfg, index)
    size, res = cfg.size_m, cfg.base_res
    f = round(cfg.truth_res / res)
    n = round(size / res)
    shape = (n, n)
    height = base_height(rng["terrain"], shape, res)
    hyd = make_water(rng["water"], height, res, size)
    stream_w = hyd.water & (hyd.channel_depth > 0.05)
    net = build_road_network(rng["tracks"], coarse_slope(height, res, f), block_mean(hyd.water.astype(float), f) > 0.5,
                        block_max(stream_w, f), cfg.truth_res, size)
    ways = net.ways
    way_dist, way_idx = way_rasters(ways, shape, res)
    half = np.array([w.width / 2 for w in ways] or [0.0])[np.maximum(way_idx, 0)]
    half = np.where(way_idx >= 0, half, -np.inf)
    # Culverts: where a way crosses the stream the channel is filled and dry.
    under = np.clip(1.0 - (way_dist - half - 1.0) / 2.0, 0.0, 1.0)
    height += hyd.channel_depth * under
    hyd.water &= ~(under > 0.5) | ~stream_w
    # Ways are graded: blend the ground toward its smoothed self across the corridor.
    smooth = gaussian_filter(height, 3.0 / res)
    wgt = np.clip(1.0 - (way_dist - half) / 2.0, 0.0, 1.0)
    wgt[hyd.water] = 0.0
    height = height * (1 - wgt) + smooth * wgt
    r = rng["ditches"]
    lines, edges = [], []
    for w in ways:
        if w.kind == "road" or (w.kind == "track" and r.random() < 0.35):
            for side in ([-1, 1] if (w.kind == "road" and r.random() < 0.6) else [r.choice([-1, 1])]):
                lines.append(w.xy)
                edges.append(side * w.width / 2)
    carve_ditches(r, height, res, hyd, lines, edges)
    drivable = way_dist <= half + 0.3
    fill = np.where(drivable, hyd.ditch_depth, 0.0)  # junctions: other ways cross the ditch on culverts
    height += fill
    hyd.ditch_depth -= fill
    border = np.zeros(shape, dtype=bool)
    b = int(8 / res)
    border[:b], border[-b:], border[:, :b], border[:, -b:] = True, True, True, True
    keep_out = (way_dist <= half + 5.0) | hyd.water | (hyd.ditch_depth > 0) | border
    n_pits = int(rng["pits"].integers(2, 7) * max(1.0, (size / 300.0) ** 2))
    pits, pit_depth = carve_pits(rng["pits"], height, res, keep_out, n_pits)
    clear = (way_dist <= half + 1.5) | (pit_depth > 0) | (gaussian_filter(hyd.water.astype(float), 2.0 / res) > 0.05)
    wet = (hyd.ditch_depth > 0) | (gaussian_filter(hyd.water.astype(float), 4.0 / res) > 0.02)
    veg = grow(rng["vegetation"], shape, res, clear, wet)
    nf = round(size / cfg.img_res)
    chm_f, top_f = stamp_crowns(veg.trees, (nf, nf), cfg.img_res)
    stems = stem_mask(veg, shape, res)
    surf = surface_cost(way_dist, way_idx, ways, veg, stem_density(veg, shape, res))
    surf = np.where(hyd.ditch_depth > 0.05, np.maximum(surf, 0.7), surf)
    cost = true_cost(height, res, f, surf, hyd.water, pit_depth, hyd.ditch_depth, stems)
    water_level = np.full(shape, np.nan)
    water_level[hyd.water] = height[hyd.water] + 0.1  # streams: shallow water over the bed
    for lake in hyd.lakes:
        m = ring_mask(lake.ring, shape, res) & hyd.water
        water_level[m] = lake.level
    refl = 0.30 + 0.08 * veg.dryness
    refl = np.where(veg.shrub_height > 0.3, 0.26, refl)
    refl = np.where(veg.forest, 0.22, refl)
    refl = np.where(hyd.ditch_depth > 0.05, 0.24, refl)
    refl = np.where(pit_depth > 0.05, 0.45, refl)
    if ways:
        kv = np.array([REFLECTANCE[w.surface_key] for w in ways])[np.maximum(way_idx, 0)]
        refl = np.where(way_dist <= half, kv, refl)
    return {"cfg": cfg, "index": index, "rng": rng, "height": height, "hyd": hyd, "net": net, "ways": ways,
            "way_dist": way_dist, "way_idx": way_idx, "pits": pits, "pit_depth": pit_depth, "veg": veg,
            "chm_f": chm_f, "top_f": top_f, "cost": cost, "water_level": water_level, "reflectance": refl,
            "shape": shape}


def landcover(w: dict, cfg: SynthConfig) -> np.ndarray:
    """uint8 land cover on the truth grid (codes OPEN .. CANOPY_EDGE) from the world's base-grid fields."""
    f = round(cfg.truth_res / cfg.base_res)
    crowns, _ = w["veg"].canopy_height(w["shape"], cfg.base_res)
    canopy = block_mean((np.nan_to_num(crowns) > 2.0).astype(float), f)
    water = block_mean(w["hyd"].water.astype(float), f) >= 0.5
    shrub = block_mean((w["veg"].shrub_height > 0.3).astype(float), f) >= 0.5
    out = np.full(canopy.shape, OPEN, np.uint8)
    out[shrub] = SHRUB
    out[canopy > 0] = CANOPY_EDGE
    out[canopy >= 0.5] = CANOPY
    out[water] = WATER_COVER
    return out


def _to_world(grid: SceneGrid, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return grid.x0 + xy[:, 0], grid.y0 - xy[:, 1]


def _lonlat(grid: SceneGrid, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return to_wgs84(grid.crs, *_to_world(grid, xy))


def _osm_layers(w: dict, grid: SceneGrid, rng: np.random.Generator, osm_base: int) -> dict:
    """OSM-like features: mapped ways (with positional error), mapped streams/ditches, lakes."""
    geoms, tags = [], {"osm_id": [], "highway": [], "tracktype": [], "waterway": [], "surface": [], "name": []}

    def add(xy: np.ndarray, **t) -> None:
        shift = rng.normal(0, 0.8, 2)  # mappers trace older imagery: a bias plus vertex jitter
        xy = xy + shift + rng.normal(0, 0.3, xy.shape)
        line = shapely.LineString(np.stack(_lonlat(grid, xy), axis=1)).simplify(2e-6)
        geoms.append(line)
        tags["osm_id"].append(osm_base + len(geoms))
        for k in ("highway", "tracktype", "waterway", "surface", "name"):
            tags[k].append(t.get(k))

    for wy in w["ways"]:
        if wy.mapped:
            surface = "gravel" if wy.kind == "road" else ("ground" if wy.kind == "path" else None)
            add(wy.xy, highway=wy.highway, tracktype=wy.tracktype, surface=surface,
                name=f"Forest Road {w['index'] + 10}" if wy.kind == "road" else None)
    for ww in w["hyd"].streams + w["hyd"].ditches:
        if ww.mapped:
            add(ww.xy, waterway=ww.kind)
    polys, ptags = [], {"osm_id": [], "natural": [], "water": []}
    for lake in w["hyd"].lakes:
        if lake.mapped:
            ring = lake.ring + rng.normal(0, 0.5, lake.ring.shape)
            ring[-1] = ring[0]
            polys.append(shapely.Polygon(np.stack(_lonlat(grid, ring), axis=1)))
            ptags["osm_id"].append(osm_base + 1000 + len(polys))
            ptags["natural"].append("water")
            ptags["water"].append("pond" if polyline_length(lake.ring) < 150 else "lake")
    return {
        "lines": {"geometry": geoms, "fields": tags, "crs": "EPSG:4326", "type": "LineString"},
        "multipolygons": {"geometry": polys, "fields": ptags, "crs": "EPSG:4326", "type": "Polygon"},
    }


def generate_scene(cfg: SynthConfig, index: int, out: str | Path) -> dict:
    """Build, drive, render and survey scene ``index``; write its raw files; return its summary."""
    t0, c0 = time.perf_counter(), time.process_time()
    out = Path(out)
    sid = scene_id(index)
    w = build_world(cfg, index)
    rng = w["rng"]
    grid_b = scene_grid(cfg, index, cfg.base_res)
    grid_t = scene_grid(cfg, index, cfg.truth_res)
    grid_i = scene_grid(cfg, index, cfg.img_res)
    cost = w["cost"]
    # --- drivers and their GPS traces
    nodes = np.vstack([w["net"].entries, w["net"].hubs])
    planner = RoutePlanner(rng["drivers"], cost, cfg.truth_res, nodes, len(w["net"].entries), cfg.size_m)
    od_pairs, plans = planner.plan_all(sid)

    def cost_at(p: np.ndarray) -> np.ndarray:
        r = np.floor(p[:, 1] / cfg.truth_res).astype(int)
        c = np.floor(p[:, 0] / cfg.truth_res).astype(int)
        inside = (r >= 0) & (r < cost.shape[0]) & (c >= 0) & (c < cost.shape[1])
        out_c = np.full(len(p), 0.05)  # outside the scene: the leads run on roads
        out_c[inside] = np.minimum(cost[r[inside], c[inside]], 0.9)
        return out_c

    rm = rng["motion"]
    day0 = np.datetime64("2023-05-01T15:00:00")  # 08:00 Pacific daylight time
    kml_traces, gpx_traces, truth_traces = [], [], []
    vehicle = [p for p in plans if p.kind == "vehicle"]
    to_gpx = {p.id for p in vehicle if rm.random() < 0.2} | {p.id for p in plans if p.kind == "walking"}
    if vehicle and not (to_gpx & {p.id for p in vehicle}):
        to_gpx.add(vehicle[int(rm.integers(len(vehicle)))].id)
    for p in plans:
        fx = drive(rm, p.xy, cost_at, p.driver, p.kind)
        start = day0 + np.timedelta64(int(rm.integers(0, 120)) * 86400 + int(rm.integers(0, 10 * 3600)), "s")
        lon, lat = _lonlat(grid_b, fx.xy)
        ele = sample_bilinear(w["height"], cfg.base_res, np.clip(fx.xy[:, 0], 0, cfg.size_m),
                              np.clip(fx.xy[:, 1], 0, cfg.size_m)) + ANTENNA_M + rm.normal(0, 0.8, len(fx.t))
        rec = {"id": p.id, "lon": lon, "lat": lat, "ele": ele, "time": iso_times(start, fx.t)}
        fmt = "gpx" if p.id in to_gpx else "kml"
        (gpx_traces if fmt == "gpx" else kml_traces).append(rec)
        inside = (fx.xy_true >= 0).all(axis=1) & (fx.xy_true <= cfg.size_m).all(axis=1)
        truth_traces.append({
            "id": p.id, "file": f"{sid}_extra.gpx" if fmt == "gpx" else f"{sid}.kml", "kind": p.kind,
            "route": p.route, "od_pair": p.od_pair, "legs": p.legs, "driver": p.driver.to_dict(),
            "length_m": round(polyline_length(p.xy), 1), "outside_m": p.outside_m,
            "share_fixes_inside": round(float(inside.mean()), 3), "deviation_from_dense_m": p.deviation_m,
            "n_fixes": len(fx.t), "duration_s": float(fx.t[-1]), "start_time": rec["time"][0],
            "stops": fx.stops,
        })
    # --- imagery
    fields = {"height": w["height"], "water": w["hyd"].water.astype(float), "ditch_depth": w["hyd"].ditch_depth,
              "pit_depth": w["pit_depth"], "shrub_height": w["veg"].shrub_height, "dryness": w["veg"].dryness,
              "forest": w["veg"].forest.astype(float), "grass_height": w["veg"].grass_height}
    rr = rng["render"]
    sun = Sun(float(rr.uniform(135, 225)), float(rr.uniform(45, 65)))
    rgb = render_rgb(rr, fields, cfg.base_res, w["ways"], w["veg"].trees, w["chm_f"], w["top_f"], cfg.img_res, sun)
    # --- LiDAR
    trees = w["veg"].trees
    conifer = np.where(w["top_f"] >= 0, trees[np.maximum(w["top_f"], 0), TCONIFER] if len(trees) else 0, -1)
    pts = simulate(rng["lidar"], cfg.size_m, cfg.density, cfg.base_res, w["height"], w["water_level"],
                   w["reflectance"], w["veg"].shrub_height, w["veg"].grass_height, w["chm_f"], cfg.img_res, conifer)
    # --- write (modalities first, truth last)
    paths = {
        "imagery": out / MODALITY_DIRS["imagery"] / f"{sid}.tif",
        "lidar": out / MODALITY_DIRS["lidar"] / f"{sid}.laz",
        "osm": out / MODALITY_DIRS["osm"] / f"{sid}.gpkg",
        "traces_kml": out / MODALITY_DIRS["traces"] / f"{sid}.kml",
        "cost": out / TRUTH_DIR / f"{sid}_cost.tif",
        "dem": out / TRUTH_DIR / f"{sid}_dem.tif",
        "landcover": out / TRUTH_DIR / f"{sid}_landcover.tif",
        "drivers": out / TRUTH_DIR / f"{sid}_drivers.json",
    }
    write_geotiff(paths["imagery"], rgb, grid_i, band_names=["red", "green", "blue"],
                  tags={"source": "lightning_trav synth", "sun_azimuth": sun.azimuth, "sun_elevation": sun.elevation})
    X, Y = _to_world(grid_b, np.stack([pts.x, pts.y], axis=1))
    write_laz(paths["lidar"], X, Y, pts.z, {
        "intensity": pts.intensity, "return_number": pts.return_number, "number_of_returns": pts.number_of_returns,
        "classification": np.full(len(pts), UNASSIGNED, np.uint8) if cfg.unclassified else pts.classification,
        "scan_angle": pts.scan_angle, "point_source_id": pts.point_source_id,
        "gps_time": pts.gps_time + 3.3e8}, grid_b.crs, SURVEY_DATE)
    write_gpkg(paths["osm"], _osm_layers(w, grid_b, rng["osm"], osm_base=(index + 1) * 100000))
    write_kml(paths["traces_kml"], sid, kml_traces)
    if gpx_traces:
        paths["traces_gpx"] = out / MODALITY_DIRS["traces"] / f"{sid}_extra.gpx"
        write_gpx(paths["traces_gpx"], gpx_traces)
    write_geotiff(paths["cost"], cost, grid_t, band_names=["true_cost"],
                  tags={"meaning": "hidden true cost C = 1 - T in [0, 1]; 1 = lethal; never a model input"})
    f = round(cfg.truth_res / cfg.base_res)
    write_geotiff(paths["dem"], block_mean(w["height"], f).astype(np.float32), grid_t, band_names=["ground_m"],
                  tags={"meaning": "true bare-earth elevation (m, the LiDAR's vertical datum), cell mean; "
                                   "under water the bed"})
    write_geotiff(paths["landcover"], landcover(w, cfg), grid_t, band_names=["landcover"],
                  tags={"meaning": LANDCOVER_MEANING})
    ways_d = [dict(wy.to_dict(), id=i) for i, wy in enumerate(w["ways"])]
    truth = {
        "scene": sid, "crs": grid_t.crs.to_string(), "truth_grid": grid_t.to_dict(),
        "local_frame": "x east, y south of the scene's top-left corner (metres)",
        "nodes": {"entries": w["net"].entries.round(2).tolist(), "hubs": w["net"].hubs.round(2).tolist()},
        "od_pairs": od_pairs, "traces": truth_traces, "ways": ways_d,
        "waterways": [{"kind": s.kind, "width_m": round(s.width, 2), "depth_m": round(s.depth, 2),
                       "mapped_in_osm": s.mapped} for s in w["hyd"].streams + w["hyd"].ditches],
        "lakes": [{"level_m": round(lk.level, 2), "mapped_in_osm": lk.mapped} for lk in w["hyd"].lakes],
        "pits": [p.to_dict() for p in w["pits"]], "n_trees": len(w["veg"].trees),
        "sun": {"azimuth": sun.azimuth, "elevation": sun.elevation},
        "lethal_share": round(float((cost >= 1.0).mean()), 4),
    }
    write_json(paths["drivers"], truth)
    return {
        "id": sid, "bounds": list(grid_t.bounds), "crs": grid_t.crs.to_string(),
        "files": {k: str(v.relative_to(out)) for k, v in paths.items()},
        "n_points": len(pts), "point_density": round(len(pts) / cfg.size_m**2, 2),
        "n_traces": len(plans), "n_vehicle_traces": len(vehicle), "n_ways": len(w["ways"]),
        "n_ways_mapped": sum(wy.mapped for wy in w["ways"]), "n_trees": len(w["veg"].trees),
        "seconds": round(time.perf_counter() - t0, 2), "cpu_seconds": round(time.process_time() - c0, 2),
    }


def _run(args: tuple[SynthConfig, int, str]) -> dict:
    return generate_scene(*args)


def generate_world(cfg: SynthConfig, out: str | Path, workers: int = 1, progress: bool = True) -> dict:
    """Generate all scenes (in parallel over ``workers`` processes) and write truth/world.json."""
    cfg.check()
    out = Path(out)
    for d in (out, *(out / d for d in (*MODALITY_DIRS.values(), TRUTH_DIR))):
        if d.exists() and not d.is_dir():
            raise InputError(f"{d}: exists and is not a folder")
    for d in (*MODALITY_DIRS.values(), TRUTH_DIR):
        (out / d).mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    jobs = [(cfg, i, str(out)) for i in range(cfg.n_scenes)]
    workers = max(1, min(workers, cfg.n_scenes))
    bar = tqdm(total=cfg.n_scenes, desc="synth scenes", unit="scene", disable=not progress)
    scenes = []
    if workers == 1:
        for j in jobs:
            scenes.append(_run(j))
            bar.update()
    else:
        ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
        with ctx.Pool(workers) as pool:
            for s in pool.imap(_run, jobs):
                scenes.append(s)
                bar.update()
    bar.close()
    world = {
        "generator": f"lightning_trav {__version__} synth", "config": cfg.to_dict(),
        "crs": layout_crs(cfg).to_string(), "scenes": scenes,
        "totals": {"scenes": len(scenes), "area_km2": round(len(scenes) * cfg.size_m**2 / 1e6, 4),
                   "points": sum(s["n_points"] for s in scenes), "traces": sum(s["n_traces"] for s in scenes)},
        "seconds": round(time.perf_counter() - t0, 2), "workers": workers,
    }
    write_json(out / TRUTH_DIR / "world.json", world)
    stale = sorted(stale_scenes(out, {s["id"] for s in scenes}))
    if stale:
        print(f"warning: {out} also holds scenes from an earlier run that are not in this world: "
              f"{', '.join(stale)}; prepare would read them too (delete them or use a fresh --out)",
              file=sys.stderr)
    return world


def stale_scenes(out: Path, current: set[str]) -> set[str]:
    """Stems of synth scenes in ``out``'s modality folders that this world did not write."""
    found = set()
    for d in MODALITY_DIRS.values():
        for p in (out / d).glob("synth*"):
            stem = p.name.split(".")[0].removesuffix("_extra")
            if stem not in current:
                found.add(stem)
    return found
