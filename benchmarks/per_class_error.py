"""Where learning loses, on a benchmark run over a synthetic world: per class of cells and per query.

    python benchmarks/per_class_error.py RESULTS [--reference geometric] [--out DIR]

RESULTS is a finished ``benchmark`` folder (table.json, rows.csv, routes/) whose scenes come
from ``lightning_trav synth`` (its ``--oracle-costmap`` pattern, or the truth found beside the
scenes' raw inputs, is the true cost). Every costmap is rebuilt as the benchmark scored it (the
same constraints, the tuned geometric weights from table.json, the models it names) and
compared with the truth per class (``lightning_trav.synth.classes``): mean cost, bias and MAE.
Printed and written to DIR (default ``RESULTS_per_class``): the class table (per_class.csv),
how learned T moved away from the priors (a uniform shift or structure), and per learned model
the queries where it is worse than the reference at d_F@1 / d_F@K and the share of each class
along its d_F@1 routes, the reference's and the drives (per_query.csv, route_shares.csv).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np
from scipy.stats import spearmanr

from lightning_trav import InputError
from lightning_trav.benchmark import per_class as pc
from lightning_trav.benchmark.baselines import GEOMETRIC_FEATURES, blend, geometric_features, priors_costmap, site_of
from lightning_trav.benchmark.external import load_external_costmap, parse_costmap_spec
from lightning_trav.benchmark.report import csv_text, write_text
from lightning_trav.benchmark.runner import Method, planner_cost
from lightning_trav.cli_errors import run_cli
from lightning_trav.data.scene import Scene, load_scene
from lightning_trav.data.training.splits import scene_entries
from lightning_trav.route_validation import truth_path
from lightning_trav.runtime.constraints import Constraints
from lightning_trav.synth.classes import CLASSES, FEATURES, scene_classes, truth_dir_of


def methods_of(doc: dict) -> list[Method]:
    """The costmaps of a benchmark run, rebuilt: its models, the priors, the train-tuned geometric blend."""
    from lightning_trav.benchmark.learned import LearnedCostmap, parse_model_spec

    out = []
    for spec in doc.get("run", {}).get("models", []):
        name, path = parse_model_spec(spec)
        lc = LearnedCostmap(path, name=name)
        out.append(Method(name, "learned", lc.costmap))
    out.append(Method("priors", "ablation", priors_costmap))
    weights = {site: np.array([w["weights"][f] for f in GEOMETRIC_FEATURES]) for site, w in
               doc.get("geometric_weights", {}).items()}
    if weights:
        def geo(scene: Scene) -> np.ndarray:
            return blend(geometric_features(scene), weights[site_of(scene)])

        out.append(Method("geometric", "baseline", geo))
    return out


def truth_of(doc: dict, scene: Scene) -> Path:
    """The scene's true cost: the run's oracle pattern, else the synthetic truth beside its raw inputs."""
    for spec in doc.get("run", {}).get("oracle_costmaps", []):
        p = parse_costmap_spec(spec).path_for(scene.scene_id)
        if p.is_file():
            return p
    p = truth_path(scene)
    if p is None:
        raise InputError(f"{scene.path}: no true cost found (no --oracle-costmap in the run, no synth truth beside it)")
    return p


def shift_structure(cost: np.ndarray, start: np.ndarray, truth: np.ndarray) -> dict:
    """How a costmap moved from its start (the priors): a uniform shift or structure, and toward the truth or not.

    On passable truth cells: the mean change, the s.d. of the change, Spearman of the map with
    its start, and Spearman of the change with the change the truth asks for (truth - start).
    """
    ok = np.isfinite(cost) & np.isfinite(start) & np.isfinite(truth) & (truth < 1.0)
    d, need = (cost - start)[ok], (truth - start)[ok]
    return {"mean_change": float(d.mean()), "sd_change": float(d.std()),
            "rho_with_start": float(spearmanr(cost[ok], start[ok]).statistic),
            "rho_change_vs_needed": float(spearmanr(d, need).statistic) if np.ptp(d) > 0 else math.nan}


def main(argv: list[str] | None = None) -> int:
    """Per-class errors and per-query comparison of a benchmark run on a synthetic world."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("results", type=Path, help="a finished benchmark results folder")
    ap.add_argument("--reference", default="geometric", help="the method each learned model is paired with")
    ap.add_argument("--out", type=Path, default=None, help="where the CSVs go (default RESULTS_per_class)")
    args = ap.parse_args(argv)
    table = args.results / "table.json"
    if not table.is_file():
        raise InputError(f"{table}: missing; {args.results} is not a finished benchmark run")
    doc = json.loads(table.read_text())
    out = args.out or args.results.with_name(args.results.name + "_per_class")
    root = Path(doc["run"]["scenes_root"])
    by_id = {e["id"]: e["path"] for e in scene_entries(root)}
    constraints = Constraints.from_dict({k: v for k, v in doc["constraints"].items() if k != "applied_to"})
    methods = methods_of(doc)
    learned = [m.name for m in methods if m.kind == "learned"]
    errors = pc.ClassErrors()
    shifts: dict[str, list[dict]] = {m: [] for m in learned}
    rows = pc.read_rows(args.results / "rows.csv")
    paired = {m: pc.paired_queries(rows, m, args.reference) for m in learned}
    for sid in doc["scenes"]:
        scene = load_scene(by_id[sid], with_rgb=bool(learned))  # scene_entries' paths include the root
        tp = truth_of(doc, scene)
        truth = load_external_costmap(tp, scene.grid)
        masks = scene_classes(truth_dir_of(tp), sid, scene.grid)
        costs = {m.name: planner_cost(m, scene, constraints) for m in methods}
        errors.add({**costs, "truth": truth}, truth, masks)
        for m in learned:
            shifts[m].append(shift_structure(costs[m], costs["priors"], truth))
        lines = pc.route_lines(args.results / "routes" / f"{sid}_utm.geojson")
        for m in learned:
            for q in paired[m]:
                if q["scene"] != sid:
                    continue
                who = {"method": (q["trajectory_id"], m), "reference": (q["trajectory_id"], args.reference),
                       "driven": (q["trajectory_id"], "driven")}
                if all(k in lines for k in who.values()):
                    q["shares"] = {w: pc.class_shares(lines[k], scene.grid, masks) for w, k in who.items()}
        print(f"{sid}: done", file=sys.stderr)
    records = errors.records()
    text = [pc.class_markdown(records)]
    text.append("How learned T moved from the priors (passable truth cells, mean over scenes)\n\n"
                "| model | mean change | s.d. of change | Spearman with priors | Spearman(change, truth - priors) |\n"
                "|---|---|---|---|---|")
    for m, s in shifts.items():
        mean = {k: float(np.mean([x[k] for x in s])) for k in s[0]}
        text.append(f"| {m} | {mean['mean_change']:+.3f} | {mean['sd_change']:.3f} | {mean['rho_with_start']:.3f} | "
                    f"{mean['rho_change_vs_needed']:.3f} |")
    text.append("")
    q_records, share_records = [], []
    for m in learned:
        s = pc.query_summary(paired[m])
        text.append(f"{m} vs {args.reference}: {s['n']} queries; worse at d_F@1 in {s['worse_1']} (by "
                    f"{s['mean_worse_by_1']:.1f} m on average, median {s['median_worse_by_1']:.1f}), mean difference "
                    f"{s['mean_delta_1']:+.2f} m; worse at d_F@K in {s['worse_k']} (by {s['mean_worse_by_k']:.1f} m), "
                    f"mean {s['mean_delta_k']:+.2f} m")
        table_m = pc.shares_table(paired[m], [*CLASSES, *FEATURES], m, args.reference)
        text += ["", pc.shares_markdown(table_m, m, args.reference)]
        q_records += [{"method": m, **{k: v for k, v in q.items() if k != "shares"}} for q in paired[m]]
        share_records += [{"method": m, **r} for r in table_m]
    write_text(out / "per_class.csv", csv_text(pc.CLASS_COLUMNS, records))
    write_text(out / "per_query.csv", csv_text(("method", "scene", "trajectory_id", "d1", "ref_d1", "delta_1", "dk",
                                                "ref_dk", "delta_k"), q_records))
    if share_records:
        write_text(out / "route_shares.csv", csv_text(tuple(share_records[0]), share_records))
    report = "\n".join(text)
    write_text(out / "per_class.md", report)
    print(report)
    print(f"written to {out}")
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(lambda: main()))

