"""The results folder: summary table (Markdown, CSV, JSON), per-row CSV, route GeoJSON, figures.

Layout of ``RESULTS/``::

    table.md, table.csv, table.json   one row per method (stats.SUMMARY_COLUMNS); table.md and
                                      table.json also say per site what the geometric weights
                                      were tuned on; table.json holds the run settings, the best
                                      baselines, the weights and the corridor ablation
    rows.csv                          one row per trajectory and method (protocol.ROW_COLUMNS)
    corridors.csv                     dense vs sparse corridor traversability per method
    corridors.md                      its summary per method (paired against the first model)
    oracle_agreement.csv              with --oracle-costmap: MAE / Spearman vs the true cost per scene
    routes/<scene>.geojson            driven paths and every candidate route, lon/lat (RFC 7946);
                                      routes/<scene>_utm.geojson the same in the scene CRS
    figures/<scene>.png               costmap per method with the driven path, the d_F@1 route
                                      (candidate 0) and the d_F@K route (closest of K)
    figures/d_frechet.png             d_F@1 and d_F@K distributions per method (one panel each)

Every file is written atomically; table.json is written last and marks a finished run.
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

import numpy as np

from lightning_trav.benchmark.protocol import ROW_COLUMNS, TrajectoryResult
from lightning_trav.benchmark.stats import SUMMARY_COLUMNS
from lightning_trav.geo.geojson import line_geometry, write_geojson_lonlat
from lightning_trav.geo.grid import SceneGrid
from lightning_trav.geo.raster_io import atomic_path
from lightning_trav.planning import cells_to_world
from lightning_trav.plotting import pyplot, save_png

FIGURE_MAX_CELLS = 1024  # costmaps are decimated to this many cells per side in figures


def _clean(v):
    """JSON/CSV-safe scalar: NaN and inf become None."""
    if isinstance(v, (float, np.floating)):
        v = float(v)
        return v if math.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    return v


def write_text(path: Path, text: str) -> Path:
    """Write a text file atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return path


def csv_text(columns: tuple[str, ...], records: list[dict]) -> str:
    """CSV of ``records`` in ``columns`` order; NaN and None become empty fields."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(columns), extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in records:
        w.writerow({k: ("" if _clean(r.get(k)) is None else _clean(r.get(k))) for k in columns})
    return buf.getvalue()


def row_record(r: TrajectoryResult) -> dict:
    """The per-row CSV fields of one result."""
    return {k: getattr(r, k) for k in ROW_COLUMNS}


def write_rows_csv(path: Path, rows: list[TrajectoryResult]) -> Path:
    """rows.csv: one line per trajectory and method."""
    return write_text(path, csv_text(ROW_COLUMNS, [row_record(r) for r in rows]))


def write_corridors_csv(path: Path, records: list[dict]) -> Path:
    """corridors.csv: T along the dense corridor and the sparse alternative, per pair and method."""
    from lightning_trav.benchmark.corridors import CORRIDOR_COLUMNS

    return write_text(path, csv_text(CORRIDOR_COLUMNS, records))


def _fmt(v, digits: int = 3) -> str:
    v = _clean(v)
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.{digits}g}" if abs(v) < 1e-3 and v != 0 else f"{v:.{digits}f}"
    return str(v)


def _percent(share) -> str:
    """A share in [0, 1] as a whole percentage (``62 %``); ``-`` when undefined."""
    v = _clean(share)
    return "-" if v is None else f"{100 * v:.0f} %"


def constraints_line(constraints: dict | None) -> str:
    """One Markdown line naming the hard-constraint thresholds the planner's costs were built with."""
    if not constraints:
        return ""
    kv = ", ".join(f"{k} {v}" for k, v in constraints.items() if k != "applied_to")
    return f"Hard constraints ({constraints.get('applied_to', 'every method')}): {kv}."


# What every column of the summary table means; printed below it in table.md and on the console.
TABLE_LEGEND = (
    "Columns (one query = one held-out driven trajectory, its start and goal):",
    "- **method**, **kind**: the costmap scored. learned: a trained model (`--model`); baseline: built in; "
    "external: a `--costmap`; oracle: a known true cost (`--oracle-costmap`); sanity: a uniform cost; ablation: "
    "the loss's priors as a costmap; optimistic: tuned on the evaluated drives. Only baseline and external "
    "rows can be the reference.",
    "- **n ok / n**: queries planned / queries scored (the others: unreachable, snap failed or degenerate; "
    "`rows.csv` has each status).",
    "- **K (distinct)**: mean candidate routes per query (K unless fewer loopless routes exist) and, in "
    "brackets, how many of them the distinct planner found (the rest: next-cheapest routes filled in).",
    "- **d_F@1 (m)**: discrete Frechet distance between the driven path and candidate 0, the cheapest route "
    "(the one the robot drives).",
    "- **d_F@K (m)**: the smallest d_F over the K candidates (the paper's protocol).",
    "- **±**: the standard deviation over the queries (population, ddof 0), not a standard error of the mean.",
    "- **win@1**, **win@K**: pairwise win rate against the reference of that figure (named above; `ref` on "
    "its own row): the percentage of the queries both planned where this method's route is closer to the "
    "drive, ties counted half (50 %: as close as the reference; table.csv holds it as a share, `win_rate`). "
    "It depends on this row and the reference only, so adding a row leaves the others unchanged.",
    "- **p@1**, **p@K**: two-sided paired Wilcoxon signed-rank p-value of d_F against the reference over the "
    "same queries.",
    "- **gap@1**, **gap@K**: gap closed, (geometric - method) / (geometric - oracle) of the mean d_F over the "
    "queries the method, geometric and the oracle all planned: 100 % = as close as the true cost, 0 % = as "
    "the tuned geometric costmap, < 0 = worse; `-` without a geometric or an oracle row.",
    "- **r_c**: mean cost along the d_F@K route / mean cost along the driven path, on the method's own "
    "costmap (< 1: the planner finds a route cheaper than the drive).",
    "- **r_d**: length of the d_F@K route / driven length (an 8-connected grid copy of the drive scores up "
    "to ~1.08).",
)


def summary_markdown(summary: list[dict], best: str | None, title: str = "Benchmark", best_1: str | None = None,
                     constraints: dict | None = None) -> str:
    """The table as Markdown: d_F@1 and d_F@K (mean +- std), candidates per query, r_c and r_d, and its legend.

    Each d_F column comes with its pairwise win rate and Wilcoxon p against its reference (best baseline).
    """
    lines = [
        f"# {title}",
        "",
        (f"d_F@1: the cheapest candidate (the route the robot drives); d_F@K: the closest of the K candidates. "
        f"Reference (win rates and Wilcoxon, the best baseline): d_F@1 {best_1 or '-'}, d_F@K {best or '-'}."),
        *([constraints_line(constraints)] if constraints else []),
        "",
        ("| method | kind | n ok / n | K (distinct) | d_F@1 (m) | win@1 | p@1 | gap@1 | d_F@K (m) | win@K | p@K | "
         "gap@K | r_c | r_d |"),
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for s in summary:
        pm = {m: f"{_fmt(s[f'{m}_mean'], 3)} ± {_fmt(s[f'{m}_std'], 3)}"
              for m in ("d_frechet_1_m", "d_frechet_m", "r_cost", "r_dist")}
        p1 = "ref" if s["method"] == best_1 else _fmt(s["wilcoxon_p_1_vs_best_baseline"], 3)
        pk = "ref" if s["method"] == best else _fmt(s["wilcoxon_p_vs_best_baseline"], 3)
        w1 = "ref" if s["method"] == best_1 else _percent(s["win_rate_1"])
        wk = "ref" if s["method"] == best else _percent(s["win_rate"])
        name = f"{s['method']} (optimistic)" if s["kind"] == "optimistic" else s["method"]
        lines.append(
            f"| {name} | {s['kind']} | {s['n_ok']} / {s['n_trajectories']} | "
            f"{_fmt(s['n_candidates_mean'], 2)} ({_fmt(s['n_distinct_mean'], 2)}) | {pm['d_frechet_1_m']} | "
            f"{w1} | {p1} | {_percent(s.get('gap_closed_1'))} | {pm['d_frechet_m']} | {wk} | {pk} | "
            f"{_percent(s.get('gap_closed'))} | "
            f"{pm['r_cost']} | {pm['r_dist']} |"
        )
    if any(s["kind"] == "optimistic" for s in summary):
        lines += ["", ("optimistic: geometric weights tuned on the evaluated trajectories themselves (in-sample); "
                      "it fits the test drives and is never the reference.")]
    lines += ["", *TABLE_LEGEND]
    return "\n".join(lines) + "\n"


def weights_markdown(weights: dict[str, dict[str, dict]]) -> str:
    """Per method and site: what the geometric weights were tuned on, and the weights."""
    rows = [(m, site, w) for m, by_site in weights.items() for site, w in sorted(by_site.items())]
    if not rows:
        return ""
    lines = ["## Geometric weights per site", "",
             "| method | site | tuned on | trajectories | scenes | mean d_F in tuning (m) | weights |",
             "|---|---|---|---|---|---|---|"]
    for m, site, w in rows:
        ws = ", ".join(f"{k} {v:.2f}" for k, v in w["weights"].items() if v > 0)
        scenes = w["tuned_on"]
        shown = ", ".join(scenes[:4]) + (f" +{len(scenes) - 4}" if len(scenes) > 4 else "")
        lines.append(f"| {m} | {site} | {w.get('tuned_on_kind', '')} | {w['n_trajectories']} | {shown} | "
                     f"{_fmt(w['mean_d_frechet_m'])} | {ws} |")
    return "\n".join(lines) + "\n"


def write_summary(out: Path, summary: list[dict], best: str | None, extra: dict, best_1: str | None = None) -> None:
    """table.md, table.csv and (last) table.json."""
    weights = {"geometric": extra.get("geometric_weights") or {},
               "geometric_insample": extra.get("geometric_insample_weights") or {}}
    md = summary_markdown(summary, best, best_1=best_1, constraints=extra.get("constraints"))
    w_md = weights_markdown({k: v for k, v in weights.items() if v})
    write_text(out / "table.md", md + ("\n" + w_md if w_md else ""))
    write_text(out / "table.csv", csv_text(SUMMARY_COLUMNS, summary))
    doc = {"best_baseline": best, "methods": [{k: _clean(v) for k, v in s.items()} for s in summary]}
    doc.update(extra)
    write_text(out / "table.json", json.dumps(_clean_tree(doc), indent=2, default=_clean_json))


def _clean_tree(o):
    """``_clean`` through nested dicts and lists: table.json stays strict JSON (no NaN)."""
    if isinstance(o, dict):
        return {k: _clean_tree(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean_tree(v) for v in o]
    return _clean(o)


def _clean_json(o):
    if isinstance(o, np.ndarray):
        return [_clean(x) for x in o.tolist()]
    if isinstance(o, (np.floating, np.integer)):
        return _clean(o)
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def _crs_member(grid: SceneGrid) -> dict:
    epsg = grid.crs.to_epsg()
    if epsg:
        return {"type": "name", "properties": {"name": f"urn:ogc:def:crs:EPSG::{epsg}"}}
    return {"type": "name", "properties": {"name": grid.crs.to_wkt()}}


def routes_geojson(scene_id: str, grid: SceneGrid, trajectories: list[dict], rows: list[TrajectoryResult]) -> dict:
    """FeatureCollection (scene CRS) of the driven paths and every candidate, chosen flagged."""
    feats = []
    for t in trajectories:
        xy = np.asarray(t["xy"], np.float64)
        feats.append({
            "type": "Feature",
            "geometry": line_geometry(xy),
            "properties": {"role": "driven", "scene": scene_id, "trajectory_id": str(t.get("id", ""))},
        })
    for r in rows:
        for i, cells in enumerate(r.candidates):
            feats.append({
                "type": "Feature",
                "geometry": line_geometry(cells_to_world(grid, cells)),  # a one-cell candidate is a Point
                "properties": {
                    "role": "candidate", "scene": scene_id, "trajectory_id": r.trajectory_id,
                    "method": r.method, "candidate_index": i, "chosen": i == r.chosen_index,
                    "d_frechet_m": _clean(r.candidate_d_frechet_m[i]),
                    "plan_cost": _clean(r.candidate_plan_cost[i]) if i < len(r.candidate_plan_cost) else None,
                },
            })
    return {"type": "FeatureCollection", "name": f"{scene_id}_routes", "crs": _crs_member(grid), "features": feats}


def write_routes_geojson(
    path: Path, scene_id: str, grid: SceneGrid, trajectories: list[dict], rows: list[TrajectoryResult]
) -> Path:
    """routes/<scene>.geojson in lon/lat (RFC 7946) and routes/<scene>_utm.geojson in the scene CRS."""
    return write_geojson_lonlat(path, routes_geojson(scene_id, grid, trajectories, rows), grid.crs)[0]


def plot_scene(
    path: Path, scene_id: str, grid: SceneGrid, costmaps: dict[str, np.ndarray],
    trajectories: list[dict], rows: list[TrajectoryResult],
) -> Path:
    """One panel per method: the costmap (inferno), driven paths (cyan), the d_F@1 and d_F@K routes.

    The d_F@1 route is candidate 0, the cheapest (what the robot drives; white); the d_F@K route is
    the candidate closest to the drive (lime, dashed). Where they are the same route both are drawn.
    """
    plt = pyplot()
    n = len(costmaps)
    ncol = min(n, 3)
    nrow = math.ceil(n / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.6 * ncol, 4.2 * nrow), squeeze=False)
    left, b, r_, t = grid.bounds
    for ax in axes.flat[n:]:
        ax.axis("off")
    for ax, (method, cost) in zip(axes.flat, costmaps.items()):
        step = max(1, math.ceil(max(cost.shape) / FIGURE_MAX_CELLS))
        im = ax.imshow(cost[::step, ::step], cmap="inferno", vmin=0.0, vmax=1.0, extent=(left, r_, b, t),
                       interpolation="nearest")
        for tr in trajectories:
            xy = np.asarray(tr["xy"])
            ax.plot(xy[:, 0], xy[:, 1], color="cyan", lw=1.6, alpha=0.9)
        for r in rows:
            if r.method == method and r.ok:
                xy = cells_to_world(grid, r.candidates[0])
                ax.plot(xy[:, 0], xy[:, 1], color="white", lw=1.0)
                xy = cells_to_world(grid, r.candidates[r.chosen_index])
                ax.plot(xy[:, 0], xy[:, 1], color="lime", lw=1.2, ls="--")
        ax.set_title(method, fontsize=10)
        ax.set_xticks([])
        ax.set_yticks([])
        fig.colorbar(im, ax=ax, fraction=0.046, pad=0.02, label="cost")
    fig.suptitle(f"{scene_id}: driven (cyan); d_F@1 route = the planner's best, cheapest (white); "
                 "d_F@K route = the closest of K candidates (lime, dashed)", fontsize=10)
    fig.tight_layout()
    return save_png(fig, path)


# The two route figures of the benchmark, as the d_F figure's panels say them.
D_FRECHET_PANELS = (
    ("d_frechet_1_m", "d_F@1: the planner's best (cheapest) route"),
    ("d_frechet_m", "d_F@K: the closest of K candidates"),
)


def plot_d_frechet(path: Path, rows: list[TrajectoryResult], methods: list[str]) -> Path:
    """Box plots of d_F@1 and d_F@K (m) per method over planned trajectories, with the points overlaid."""
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(2 * (1.4 * len(methods) + 2.5), 4.0), sharey=True, squeeze=False)
    pos = np.arange(1, len(methods) + 1)
    for ax, (metric, title) in zip(axes.flat, D_FRECHET_PANELS):
        data = [[getattr(r, metric) for r in rows if r.method == m and r.ok and math.isfinite(getattr(r, metric))]
                for m in methods]
        keep = [i for i, d in enumerate(data) if d]
        if keep:
            ax.boxplot([data[i] for i in keep], positions=pos[keep], widths=0.5, showfliers=False)
            rng = np.random.default_rng(0)
            for i in keep:
                ax.scatter(pos[i] + rng.uniform(-0.12, 0.12, len(data[i])), data[i], s=9, alpha=0.6,
                           color="tab:blue")
        ax.set_xticks(pos, methods, rotation=20)
        ax.set_title(title, fontsize=10)
    axes[0, 0].set_ylabel("d_F to the driven path (m)")
    fig.suptitle("Frechet distance to the driven path per method", fontsize=11)
    fig.tight_layout()
    return save_png(fig, path)
