"""Where a costmap loses: its error against the true cost per class of cells, and per query against a reference.

The oracle agreement (``agreement.py``) gives one Spearman per scene; it cannot say which
surfaces a map gets wrong. Here the cells are split by what lies on them (any boolean masks,
e.g. ``lightning_trav.synth.classes.scene_classes``) and each costmap's mean cost, bias and
mean absolute error against the truth are summed per class over the scenes (cell-weighted).
The per-query comparison reads a benchmark run's ``rows.csv`` and route GeoJSON: per query the
d_F of a method minus a reference's, and the share of each class along both methods' d_F@1
routes (candidate 0, what the robot drives) and along the drive.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from lightning_trav.geo.grid import SceneGrid
from lightning_trav.geo.polyline import resample_by_arclength

CLASS_COLUMNS = ("class", "method", "n_cells", "share", "truth_mean", "mean", "bias", "mae")


class ClassErrors:
    """Running sums per (class, method) of cost, true cost and absolute error over the scenes added."""

    def __init__(self) -> None:
        self._sums: dict[tuple[str, str], np.ndarray] = {}  # -> [n, sum cost, sum truth, sum |err|]
        self._cells: dict[str, int] = {}  # class -> cells
        self._total = 0
        self.classes: list[str] = []
        self.methods: list[str] = []

    def add(self, costmaps: Mapping[str, np.ndarray], truth: np.ndarray, masks: Mapping[str, np.ndarray]) -> None:
        """One scene: each costmap's cells in each class where it and the truth are finite."""
        finite = np.isfinite(truth)
        self._total += int(finite.sum())
        for cname, mask in masks.items():
            if cname not in self.classes:
                self.classes.append(cname)
            m = mask & finite
            self._cells[cname] = self._cells.get(cname, 0) + int(m.sum())
            for name, cost in costmaps.items():
                if name not in self.methods:
                    self.methods.append(name)
                mm = m & np.isfinite(cost)
                c, t = cost[mm].astype(np.float64), truth[mm].astype(np.float64)
                s = np.array([mm.sum(), c.sum(), t.sum(), np.abs(c - t).sum()], np.float64)
                key = (cname, name)
                self._sums[key] = self._sums[key] + s if key in self._sums else s

    def records(self) -> list[dict]:
        """One CLASS_COLUMNS record per (class, method): mean cost, mean truth, bias (mean - truth), MAE."""
        out = []
        for cname in self.classes:
            for name in self.methods:
                n, c, t, a = self._sums.get((cname, name), np.zeros(4))
                out.append({
                    "class": cname, "method": name, "n_cells": int(n),
                    "share": self._cells.get(cname, 0) / self._total if self._total else math.nan,
                    "truth_mean": t / n if n else math.nan, "mean": c / n if n else math.nan,
                    "bias": (c - t) / n if n else math.nan, "mae": a / n if n else math.nan,
                })
        return out


def class_markdown(records: list[dict], title: str = "Mean cost per class (bias vs truth in brackets)") -> str:
    """Rows = classes, columns = the true mean then each method's mean (bias) and MAE."""
    if not records:
        return ""
    methods = list(dict.fromkeys(r["method"] for r in records))
    by = {(r["class"], r["method"]): r for r in records}
    lines = [title, "", "| class | cells | truth | " + " | ".join(f"{m} (bias) | {m} MAE" for m in methods) + " |",
             "|---|---|---|" + "---|---|" * len(methods)]
    for cname in dict.fromkeys(r["class"] for r in records):
        first = by[(cname, methods[0])]
        cells = [f"{_f(by[(cname, m)]['mean'])} ({_f(by[(cname, m)]['bias'], signed=True)}) | "
                 f"{_f(by[(cname, m)]['mae'])}" for m in methods]
        head = f"| {cname} | {100 * first['share']:.1f} % | {_f(first['truth_mean'])} | "
        lines.append(head + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _f(v: float, signed: bool = False) -> str:
    if v is None or not math.isfinite(v):
        return "-"
    return f"{v:+.2f}" if signed else f"{v:.2f}"


# -- per query -------------------------------------------------------------------------------
def read_rows(path: str | Path) -> list[dict]:
    """A benchmark's rows.csv as dicts."""
    with Path(path).open() as fh:
        return list(csv.DictReader(fh))


def paired_queries(rows: list[dict], method: str, reference: str) -> list[dict]:
    """Queries both methods planned: scene, trajectory_id, d_F@1 and d_F@K of each and the differences."""
    ok = {(r["scene"], r["trajectory_id"], r["method"]): r for r in rows if r["status"] == "ok"}
    out = []
    for (scene, tid, m), r in ok.items():
        ref = ok.get((scene, tid, reference))
        if m != method or ref is None:
            continue
        d1, dk = float(r["d_frechet_1_m"]), float(r["d_frechet_m"])
        r1, rk = float(ref["d_frechet_1_m"]), float(ref["d_frechet_m"])
        out.append({"scene": scene, "trajectory_id": tid, "d1": d1, "dk": dk, "ref_d1": r1, "ref_dk": rk,
                    "delta_1": d1 - r1, "delta_k": dk - rk})
    return sorted(out, key=lambda q: (q["scene"], q["trajectory_id"]))


def route_lines(geojson_path: str | Path) -> dict[tuple[str, str], np.ndarray]:
    """(trajectory_id, method or "driven") -> world (N, 2) line: the driven paths and every d_F@1 route.

    Reads a benchmark's ``routes/<scene>_utm.geojson`` (the scene CRS); candidate 0 is the route
    the robot drives.
    """
    doc = json.loads(Path(geojson_path).read_text())
    out = {}
    for f in doc["features"]:
        p, g = f["properties"], f["geometry"]
        xy = np.asarray(g["coordinates"], np.float64).reshape(-1, 2)
        if p["role"] == "driven":
            out[(p["trajectory_id"], "driven")] = xy
        elif p["role"] == "candidate" and p["candidate_index"] == 0:
            out[(p["trajectory_id"], p["method"])] = xy
    return out


def class_shares(xy: np.ndarray, grid: SceneGrid, masks: Mapping[str, np.ndarray]) -> dict[str, float]:
    """Share of a world polyline's length (resampled at one cell) in each mask; cells off the grid left out."""
    pts = resample_by_arclength(xy, grid.res) if len(xy) > 1 else xy
    r, c = grid.world_to_cell(pts[:, 0], pts[:, 1])
    inside = grid.contains_cell(r, c)
    r, c = r[inside], c[inside]
    n = len(r)
    return {k: float(m[r, c].mean()) if n else math.nan for k, m in masks.items()}


def query_summary(queries: list[dict]) -> dict:
    """How often and by how much the method is worse than the reference, at @1 and @K."""
    out = {"n": len(queries)}
    for k in ("1", "k"):
        d = np.array([q[f"delta_{k}"] for q in queries], np.float64)
        worse = d[d > 0]
        out[f"worse_{k}"] = int((d > 0).sum())
        out[f"mean_delta_{k}"] = float(d.mean()) if len(d) else math.nan
        out[f"mean_worse_by_{k}"] = float(worse.mean()) if len(worse) else math.nan
        out[f"median_worse_by_{k}"] = float(np.median(worse)) if len(worse) else math.nan
    return out


def shares_table(queries: list[dict], classes: list[str], method: str, reference: str) -> list[dict]:
    """Per class: mean share along the method's route, the reference's and the drive, where the method is worse / not.

    Each query needs ``shares`` ({"method"|"reference"|"driven": {class: share}}).
    """
    out = []
    for cname in classes:
        rec = {"class": cname}
        for group, pick in (("worse", lambda q: q["delta_1"] > 0), ("not_worse", lambda q: q["delta_1"] <= 0)):
            qs = [q for q in queries if pick(q) and "shares" in q]
            for who in ("method", "reference", "driven"):
                v = [q["shares"][who].get(cname, math.nan) for q in qs]
                v = [x for x in v if math.isfinite(x)]
                rec[f"{group}_{who}"] = float(np.mean(v)) if v else math.nan
        out.append(rec)
    return out


def shares_markdown(table: list[dict], method: str, reference: str) -> str:
    """The shares table as Markdown (d_F@1 routes: candidate 0)."""
    lines = [f"Share of route length per class, d_F@1 routes ({method} worse than {reference} / not worse)", "",
             f"| class | {method} route, worse | {reference} route, worse | drive, worse | {method} route, not worse | "
             f"{reference} route, not worse | drive, not worse |", "|---|---|---|---|---|---|---|"]
    for r in table:
        cells = [r[f"{g}_{w}"] for g in ("worse", "not_worse") for w in ("method", "reference", "driven")]
        lines.append(f"| {r['class']} | " + " | ".join("-" if not math.isfinite(v) else f"{100 * v:.1f} %"
                                                       for v in cells) + " |")
    return "\n".join(lines) + "\n"
