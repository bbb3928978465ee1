"""Corridor ablation: does a costmap favour the corridor humans drive most over a rarer alternative?

Found from a scene's own trajectories, no truth needed:

1. traces whose two ends both lie within ``endpoint_radius_m`` of a group's first trace (in
   either direction; reversed traces are flipped) form an endpoint group;
2. inside a group, traces are clustered by discrete Frechet distance with single linkage at
   ``frechet_threshold_m``: every trace of one cluster is more than the threshold from every
   trace of another, so two clusters are genuinely different ways between the same ends;
3. the largest cluster, if it holds at least ``min_dense`` traces, is the dense corridor; the
   largest other, strictly smaller cluster is the sparse alternative.

Per costmap, T along a corridor is the mean over its traces of 1 - (length-weighted mean cost
along the trace), and Delta = T_dense - T_sparse: positive when the map prefers the corridor
humans chose most.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.cluster.hierarchy import fcluster, linkage
from scipy.spatial.distance import squareform

from lightning_trav.benchmark.protocol import driven_mean_cost, resample_polyline
from lightning_trav.geo.grid import SceneGrid
from lightning_trav.planning import frechet

CORRIDOR_COLUMNS = ("scene", "pair_id", "method", "n_dense", "n_sparse", "separation_m", "t_dense", "t_sparse", "delta")


@dataclass
class CorridorPair:
    """A dense corridor and a sparse alternative between the same endpoints."""

    scene: str
    pair_id: str
    dense: list[dict]  # trajectories, oriented like the group's first trace
    sparse: list[dict]
    separation_m: float  # smallest Frechet distance between a dense and a sparse trace

    @property
    def dense_ids(self) -> list[str]:
        """Ids of the dense corridor's traces."""
        return [str(t.get("id", "")) for t in self.dense]

    @property
    def sparse_ids(self) -> list[str]:
        """Ids of the sparse alternative's traces."""
        return [str(t.get("id", "")) for t in self.sparse]


def _ends_match(a: np.ndarray, b: np.ndarray, radius: float) -> int:
    """+1 if b runs like a (both ends within radius), -1 if reversed, 0 if neither."""
    if np.hypot(*(a[0] - b[0])) <= radius and np.hypot(*(a[-1] - b[-1])) <= radius:
        return 1
    if np.hypot(*(a[0] - b[-1])) <= radius and np.hypot(*(a[-1] - b[0])) <= radius:
        return -1
    return 0


def endpoint_groups(trajectories: list[dict], radius: float) -> list[list[dict]]:
    """Traces grouped by shared endpoints (anchored on each group's first trace), oriented alike."""
    groups: list[list[dict]] = []
    for t in trajectories:
        xy = np.asarray(t["xy"], np.float64)
        if len(xy) < 2:
            continue
        for g in groups:
            s = _ends_match(np.asarray(g[0]["xy"]), xy, radius)
            if s:
                g.append(t if s > 0 else {**t, "xy": xy[::-1].copy()})
                break
        else:
            groups.append([{**t, "xy": xy}])
    return groups


def frechet_matrix(trajs: list[dict], step: float) -> np.ndarray:
    """Pairwise discrete Frechet distances of traces resampled at ``step``."""
    pts = [resample_polyline(t["xy"], step) for t in trajs]
    n = len(pts)
    d = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1, n):
            d[i, j] = d[j, i] = frechet(pts[i], pts[j])
    return d


def find_corridor_pairs(
    scene: str,
    trajectories: list[dict],
    *,
    endpoint_radius_m: float = 15.0,
    frechet_threshold_m: float = 12.0,
    min_dense: int = 3,
    step_m: float = 1.0,
) -> list[CorridorPair]:
    """Dense-corridor / sparse-alternative pairs among a scene's trajectories (world metres)."""
    out = []
    for gi, group in enumerate(endpoint_groups(trajectories, endpoint_radius_m)):
        if len(group) < min_dense + 1:
            continue
        d = frechet_matrix(group, step_m)
        labels = fcluster(linkage(squareform(d, checks=False), method="single"), t=frechet_threshold_m,
                          criterion="distance")
        sizes = {lab: int((labels == lab).sum()) for lab in np.unique(labels)}
        order = sorted(sizes, key=lambda lab: (-sizes[lab], lab))
        dense = order[0]
        if sizes[dense] < min_dense or len(order) < 2 or sizes[order[1]] >= sizes[dense]:
            continue
        sparse = order[1]
        di, si = np.flatnonzero(labels == dense), np.flatnonzero(labels == sparse)
        sep = float(d[np.ix_(di, si)].min())
        out.append(CorridorPair(scene, f"{scene}_g{gi}", [group[i] for i in di], [group[i] for i in si], sep))
    return out


def corridor_traversability(cost: np.ndarray, grid: SceneGrid, trajs: list[dict]) -> float:
    """Mean over traces of 1 - mean cost along the trace."""
    vals = [1.0 - driven_mean_cost(cost, grid, t["xy"]) for t in trajs]
    vals = [v for v in vals if math.isfinite(v)]
    return float(np.mean(vals)) if vals else math.nan


def corridor_rows(pairs: list[CorridorPair], method: str, cost: np.ndarray, grid: SceneGrid) -> list[dict]:
    """One CORRIDOR_COLUMNS record per pair for one costmap."""
    rows = []
    for p in pairs:
        td = corridor_traversability(cost, grid, p.dense)
        ts = corridor_traversability(cost, grid, p.sparse)
        rows.append({
            "scene": p.scene, "pair_id": p.pair_id, "method": method, "n_dense": len(p.dense),
            "n_sparse": len(p.sparse), "separation_m": p.separation_m, "t_dense": td, "t_sparse": ts,
            "delta": td - ts,
        })
    return rows


def corridor_summary(rows: list[dict]) -> list[dict]:
    """Per method: mean +- std of T_dense, T_sparse and Delta, and the share of pairs with Delta > 0."""
    out = []
    for m in dict.fromkeys(r["method"] for r in rows):
        mine = [r for r in rows if r["method"] == m and math.isfinite(r["delta"])]
        if not mine:
            continue
        rec = {"method": m, "n_pairs": len(mine)}
        for k in ("t_dense", "t_sparse", "delta"):
            v = np.asarray([r[k] for r in mine])
            rec[f"{k}_mean"], rec[f"{k}_std"] = float(v.mean()), float(v.std())
        rec["share_delta_positive"] = float(np.mean([r["delta"] > 0 for r in mine]))
        out.append(rec)
    return out
