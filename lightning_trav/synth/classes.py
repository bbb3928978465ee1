"""Land-cover classes and terrain features of a synthetic scene, on any grid: where a costmap errs.

The truth folder holds the cost, the DEM and a coarse land cover, but not the ways: tracks and
footpaths, the classes routes are made of, exist only inside the generator. Every scene follows
from (seed, index) alone, so its fields are rebuilt (:func:`lightning_trav.synth.world.build_world`,
under a second per scene: no imagery or LiDAR) from the config ``truth/world.json`` records, and
each class is read where the generator's surface cost reads it (``cost.surface_cost``: ways
over forest over shrubs over meadow; water, ditches and pits lethal or nearly so).

Classes partition the cells (first that applies): water, track (roads and tracks), footpath,
ditch_pit, forest, shrub, grass. Features overlap them: water_edge (within ``WATER_EDGE_M`` of
water), slope bands (the true DEM's slope, as the true cost computes it) and lethal (true cost 1).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from scipy.ndimage import distance_transform_edt

from lightning_trav import InputError
from lightning_trav.geo.grid import SceneGrid
from lightning_trav.synth.config import TRUTH_DIR, SynthConfig, scene_id

CLASSES = ("water", "track", "footpath", "ditch_pit", "forest", "shrub", "grass")
WATER_EDGE_M = 3.0
SLOPE_BANDS_DEG = ((0.0, 5.0), (5.0, 10.0), (10.0, 20.0), (20.0, 30.0), (30.0, 90.0))
FEATURES = ("water_edge", *(f"slope_{a:g}_{b:g}" for a, b in SLOPE_BANDS_DEG), "lethal")


def world_config(truth_dir: str | Path) -> SynthConfig:
    """The config a world was generated with (``truth/world.json``)."""
    path = Path(truth_dir) / "world.json"
    if not path.is_file():
        raise InputError(f"{path}: missing; {truth_dir} is not a synthetic world's truth folder")
    try:
        return SynthConfig(**json.loads(path.read_text())["config"])
    except (json.JSONDecodeError, KeyError, TypeError) as exc:
        raise InputError(f"{path}: not a synth world record ({exc})") from None


def scene_index(cfg: SynthConfig, sid: str) -> int:
    """The generator's index of scene ``sid`` (``synthNNN``)."""
    for i in range(cfg.n_scenes):
        if scene_id(i) == sid:
            return i
    raise InputError(f"scene {sid}: not one of the {cfg.n_scenes} scenes of this synthetic world")


def base_classes(w: dict) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """(class index per base-grid pixel into CLASSES, feature masks on the base grid) of a built world."""
    veg, hyd, ways = w["veg"], w["hyd"], w["ways"]
    out = np.full(w["shape"], CLASSES.index("grass"), np.uint8)
    # later assignments win: the order of surface_cost, then the lethal surfaces
    out[veg.shrub_height > 0.3] = CLASSES.index("shrub")
    out[veg.forest] = CLASSES.index("forest")
    out[(hyd.ditch_depth > 0.05) | (w["pit_depth"] > 0.05)] = CLASSES.index("ditch_pit")
    if ways:
        idx = np.maximum(w["way_idx"], 0)
        half = np.array([x.width / 2.0 for x in ways])[idx]
        kind = np.array([x.kind for x in ways])[idx]
        on = (w["way_idx"] >= 0) & (w["way_dist"] <= half)
        out[on & (kind == "path")] = CLASSES.index("footpath")
        out[on & (kind != "path")] = CLASSES.index("track")
    out[hyd.water] = CLASSES.index("water")
    dist = distance_transform_edt(~hyd.water) * w["cfg"].base_res
    return out, {"water_edge": (dist > 0) & (dist <= WATER_EDGE_M)}


def scene_classes(truth_dir: str | Path, sid: str, grid: SceneGrid) -> dict[str, np.ndarray]:
    """Boolean masks on ``grid`` of every class and feature of scene ``sid`` (by the cell centres).

    Cells whose centre lies outside the generated scene belong to none.
    """
    from lightning_trav.synth.tracks import coarse_slope
    from lightning_trav.synth.world import build_world, scene_grid

    cfg = world_config(truth_dir)
    index = scene_index(cfg, sid)
    w = build_world(cfg, index)
    cls, feats = base_classes(w)
    f = round(cfg.truth_res / cfg.base_res)
    slope = coarse_slope(w["height"], cfg.base_res, f)  # the true cost's slope, on the truth grid
    truth_cost = w["cost"]
    rows, cols = np.indices(grid.shape)
    x, y = grid.cell_to_world(rows, cols)  # cell centres

    def sample(g: SceneGrid, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r, c = g.world_to_cell(x, y)
        r, c = np.asarray(r, np.int64), np.asarray(c, np.int64)
        inside = (r >= 0) & (r < shape[0]) & (c >= 0) & (c < shape[1])
        return np.where(inside, r, 0), np.where(inside, c, 0), inside

    rb, cb, inb = sample(scene_grid(cfg, index, cfg.base_res), cls.shape)
    rt, ct, intr = sample(scene_grid(cfg, index, cfg.truth_res), slope.shape)
    out = {name: inb & (cls[rb, cb] == i) for i, name in enumerate(CLASSES)}
    out["water_edge"] = inb & feats["water_edge"][rb, cb]
    s = slope[rt, ct]
    for (a, b), name in zip(SLOPE_BANDS_DEG, FEATURES[1:-1]):
        out[name] = intr & (s >= a) & (s < b)
    out["lethal"] = intr & (truth_cost[rt, ct] >= 1.0)
    return out


def truth_dir_of(cost_path: str | Path) -> Path:
    """The truth folder holding a ``<scene>_cost.tif`` (its parent, named ``truth``)."""
    p = Path(cost_path).parent
    if p.name != TRUTH_DIR:
        raise InputError(f"{cost_path}: not in a synthetic world's {TRUTH_DIR}/ folder")
    return p
