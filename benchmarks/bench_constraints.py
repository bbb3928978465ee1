"""How well the evidence-based lethal masks match a synthetic world's true lethal cells.

For each threshold choice, over the prepared scenes of a synthetic world (default: the unseen
world of ``benchmarks/route_quality.sh``) and the world's hidden truth
(``RAW/truth/<scene>_cost.tif``, lethal exactly where the cost is 1):

* ``caught``: share of truly lethal cells the masks make lethal (target: >= 90 %);
* ``driven``: share of driven cells (cells the scenes' trajectories pass through) made lethal
  (target: <= 2 %);
* ``lethal``: share of all cells made lethal (for scale: the truth's own share is printed);
* ``driven fp``: share of driven cells made lethal that are not truly lethal (the truth itself
  makes some driven cells lethal: GPS noise beside ditches and streams, culverts of unmapped
  tracks; these cells are the masks' own mistakes);
* ``precision``: share of the cells made lethal that are truly lethal;
* ``blocked``: share of the trajectories whose start and goal no passable path joins (after the
  benchmark's 5 m endpoint snap): queries the planner can no longer answer (target: <= 3 %).

Rows: the named choices (the shipped default, the old OSM-water-only default, the all-returns
path), then a grid over the ground model's thresholds (slope x step x water evidence). The
``chosen`` line names the grid row that catches the most truly lethal cells while meeting the
driven and blocked targets: how the defaults in ``runtime/constraints.py`` were picked.

The truth lives on its own grid (1 m in the default world; the scenes are on the LiDAR grid,
1.2 m): the lethal indicator is averaged onto the scene grid (``Resampling.average``, the area
share of each scene cell that is truly lethal) and a scene cell counts as truly lethal when
more than half of it is. The learned cost never reaches 1 (a sigmoid), so the planner's lethal
cells are the masks' alone; ``--model`` adds the learned cost's own ``cost >= 1`` cells to check.

    python benchmarks/bench_constraints.py [--world /work/notes/rq10/full/unseen] [--model m.onnx] [--no-grid]
"""

from __future__ import annotations

import argparse
import itertools
import sys
from pathlib import Path

import numpy as np
import rasterio
from rasterio.warp import Resampling, reproject
from scipy import ndimage

from lightning_trav.data.raw.rasterize import polyline_cells
from lightning_trav.data.scene import list_scenes, load_scene
from lightning_trav.runtime.constraints import LETHAL_COST, Constraints, constraint_masks

DEFAULT_WORLD = Path("/work/notes/rq10/full/unseen")
TRUTH_SHARE = 0.5  # a scene cell is truly lethal when more than this share of its area is

OSM_ONLY = Constraints(water_evidence_min=None, max_slope_deg=None, max_step_m=None)  # the default before
# (label, constraints) rows: the shipped default, the old default, the all-returns path, single checks.
CHOICES = [
    ("default", Constraints()),
    ("old default (OSM water)", OSM_ONLY),
    ("none", Constraints(water=False, water_evidence_min=None, max_slope_deg=None, max_step_m=None)),
    ("returns slope>30", Constraints(water_evidence_min=None, max_slope_deg=30.0, max_step_m=None,
                                     terrain="returns")),
    ("returns step>0.5", Constraints(water_evidence_min=None, max_slope_deg=None, max_step_m=0.5,
                                     terrain="returns")),
    ("default, no crossings", Constraints(water_crossings=False)),
    ("default+dilate1", Constraints(dilate_cells=1)),
    ("default+no_lidar lethal", Constraints(no_lidar="lethal")),
]
# The grid over the ground model's thresholds (None: that check off).
GRID_SLOPE_DEG = (None, 20.0, 25.0, 30.0, 35.0, 40.0)
GRID_STEP_M = (None, 0.3, 0.5, 0.75, 1.0, 1.5)
GRID_WATER = (None, 0.3, 0.5, 0.7)
TARGETS = {"caught": 90.0, "driven": 2.0, "blocked": 3.0}  # caught >=, driven <=, blocked <= (%)
SNAP_RADIUS_M = 5.0  # the benchmark's default endpoint snap


def truth_lethal(path: Path, grid) -> np.ndarray:
    """Boolean (H, W) on the scene grid: cells more than TRUTH_SHARE truly lethal."""
    with rasterio.open(path) as src:
        ind = (src.read(1) >= LETHAL_COST).astype(np.float32)
        share = np.full(grid.shape, np.nan, np.float32)
        reproject(ind, share, src_transform=src.transform, src_crs=src.crs, dst_transform=grid.transform,
                  dst_crs=grid.crs, resampling=Resampling.average, dst_nodata=np.nan)
    return np.nan_to_num(share, nan=0.0) > TRUTH_SHARE


def driven_cells(scene) -> np.ndarray:
    """Boolean (H, W): cells any trajectory of the scene passes through (polylines at one cell)."""
    out = np.zeros(scene.grid.shape, bool)
    for t in scene.trajectories:
        r, c = polyline_cells(scene.grid, np.asarray(t["xy"], np.float64))
        out[r, c] = True
    return out


def blocked_queries(scene, lethal: np.ndarray) -> tuple[int, int]:
    """(queries, queries whose endpoints no passable 8-connected path joins after a 5 m snap)."""
    lab, _ = ndimage.label(~lethal, structure=np.ones((3, 3), bool))
    dist, (ri, ci) = ndimage.distance_transform_edt(lab == 0, return_indices=True)
    radius = SNAP_RADIUS_M / scene.grid.res
    n = bad = 0
    for t in scene.trajectories:
        xy = np.asarray(t["xy"], np.float64)[[0, -1]]
        r, c = scene.grid.world_to_cell(xy[:, 0], xy[:, 1])
        r, c = np.clip(r, 0, lab.shape[0] - 1), np.clip(c, 0, lab.shape[1] - 1)
        ends = [lab[ri[a, b], ci[a, b]] if dist[a, b] <= radius else 0 for a, b in zip(r, c)]
        n += 1
        bad += int(ends[0] == 0 or ends[0] != ends[1])
    return n, bad


def _txt(v: float | None) -> str:
    return "off" if v is None else f"{v:g}"


def score(data: list, c: Constraints, n_truth: int, n_driven: int, n_cells: int) -> tuple[float, ...]:
    """(caught, driven, driven fp, lethal, precision, blocked) in % for thresholds ``c`` over the world's scenes."""
    caught = driven = driven_fp = lethal = n_q = n_bad = 0
    for s, truth, drv, own in data:
        m = constraint_masks(s.rasters, c, s.scene_id).lethal | own
        caught += int((m & truth).sum())
        driven += int((m & drv).sum())
        driven_fp += int((m & drv & ~truth).sum())
        lethal += int(m.sum())
        q, bad = blocked_queries(s, m)
        n_q, n_bad = n_q + q, n_bad + bad
    return (100 * caught / max(n_truth, 1), 100 * driven / max(n_driven, 1), 100 * driven_fp / max(n_driven, 1),
            100 * lethal / n_cells, 100 * caught / max(lethal, 1), 100 * n_bad / max(n_q, 1))


def main(argv: list[str] | None = None) -> int:
    """Print caught / driven / lethal shares per threshold choice."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--world", type=Path, default=DEFAULT_WORLD, help="world folder with scenes/ and raw/truth/")
    p.add_argument("--model", type=Path, default=None, help="also count the learned cost's own cost >= 1 cells")
    p.add_argument("--no-grid", action="store_true", help="only the named choices, not the threshold grid")
    args = p.parse_args(argv)
    scenes = [load_scene(d, with_rgb=args.model is not None) for d in list_scenes(args.world / "scenes")]
    learned = None
    if args.model is not None:
        from lightning_trav.benchmark.learned import LearnedCostmap

        learned = LearnedCostmap(args.model)
    data = []
    for s in scenes:
        own = np.zeros(s.grid.shape, bool)
        if learned is not None:
            own = learned.costmap(s) >= LETHAL_COST
        data.append((s, truth_lethal(args.world / "raw" / "truth" / f"{s.scene_id}_cost.tif", s.grid),
                     driven_cells(s), own))
    n_truth = sum(int(t.sum()) for _, t, _, _ in data)
    n_driven = sum(int(d.sum()) for _, _, d, _ in data)
    n_cells = sum(t.size for _, t, _, _ in data)
    truth_on_driven = sum(int((t & d).sum()) for _, t, d, _ in data)
    print(f"world {args.world}: {len(data)} scenes, {n_cells} cells; truly lethal {n_truth} "
          f"({100 * n_truth / n_cells:.1f} %), driven {n_driven}, truly lethal among driven "
          f"{100 * truth_on_driven / max(n_driven, 1):.2f} % (GPS noise and truth-grid resampling)")
    if learned is not None:
        own = sum(int(o.sum()) for *_, o in data)
        print(f"learned cost >= {LETHAL_COST} by itself: {own} cells")
    print(f"targets: caught >= {TARGETS['caught']:.0f} %, driven <= {TARGETS['driven']:.0f} %, "
          f"blocked <= {TARGETS['blocked']:.0f} %")
    print(f"| {'choice':<28} | caught % | driven % | driven fp % | lethal % | precision % | blocked % | constraints |")
    print("|" + "|".join(["-" * 30, "-" * 10, "-" * 10, "-" * 13, "-" * 10, "-" * 13, "-" * 11, "-" * 13]) + "|")
    rows = [(label, c) for label, c in CHOICES]
    if not args.no_grid:
        rows += [(f"slope {_txt(a)} step {_txt(b)} water {_txt(w)}",
                  Constraints(max_slope_deg=a, max_step_m=b, water_evidence_min=w))
                 for a, b, w in itertools.product(GRID_SLOPE_DEG, GRID_STEP_M, GRID_WATER)]
    best: list = [None, None]  # the best row by each choosing rule (see the end)
    for i, (label, c) in enumerate(rows):
        caught, driven, driven_fp, lethal, precision, blocked = score(data, c, n_truth, n_driven, n_cells)
        changed = {k: v for k, v in c.to_dict().items() if v != getattr(Constraints(), k)}
        print(f"| {label:<28} | {caught:8.1f} | {driven:8.2f} | {driven_fp:11.2f} | {lethal:8.1f} | "
              f"{precision:11.1f} | {blocked:9.1f} | {changed or 'defaults'} |")
        if i < len(CHOICES) or blocked > TARGETS["blocked"]:
            continue
        for rule, value in ((0, driven), (1, driven_fp)):
            if value <= TARGETS["driven"] and (best[rule] is None or caught > best[rule][0]):
                best[rule] = (caught, driven, driven_fp, blocked, label)
    rules = ("within the driven and blocked targets",
             "within the blocked target, driven cells not truly lethal <= the driven target (driven fp)")
    for rule, b in enumerate(best):
        if b is None:
            print(f"no grid row catches anything {rules[rule]}")
        else:
            print(f"most caught {rules[rule]}: {b[4]} (caught {b[0]:.1f} %, driven {b[1]:.2f} %, "
                  f"driven fp {b[2]:.2f} %, blocked {b[3]:.1f} %)")
    print(f"defaults: {Constraints().to_dict()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
