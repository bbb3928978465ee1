"""Corridor ablation: does a costmap favour the corridor humans drive most over a rarer alternative?

Found from a scene's own trajectories, no truth needed:

1. anchors: the trajectories' end points, merged when within ``endpoint_radius_m``, where at
   least ``min_support`` traces end (scene entries, hubs where trips start or end);
2. for every pair of anchors (A, B), each trace that passes within the radius of A and of B
   contributes its shortest section from A to B (oriented A -> B). A trace that simply starts
   at A and ends at B contributes itself, so this is "trajectories with nearby endpoints",
   extended to traces that chain several trips through A and B;
3. the sections are clustered by discrete Frechet distance with single linkage at
   ``frechet_threshold_m``: every section of one cluster is more than the threshold from
   every section of another, so two clusters are genuinely different ways from A to B;
4. the largest cluster, if it holds at least ``min_dense`` traces, is the dense corridor; the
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

from lightning_trav.benchmark.protocol import driven_mean_cost
from lightning_trav.geo.grid import SceneGrid
from lightning_trav.geo.polyline import cumulative_length, polyline_length, resample_by_arclength
from lightning_trav.planning import frechet

CORRIDOR_COLUMNS = (
    "scene", "pair_id", "method", "a_x", "a_y", "b_x", "b_y", "n_dense", "n_sparse", "separation_m",
    "t_dense", "t_sparse", "delta",
)


@dataclass
class CorridorPair:
    """A dense corridor and a sparse alternative between the same endpoints."""

    scene: str
    pair_id: str
    dense: list[dict]  # sections of trajectories from anchor A to anchor B
    sparse: list[dict]
    separation_m: float  # smallest Frechet distance between a dense and a sparse trace
    anchor_a: tuple[float, float] = (np.nan, np.nan)
    anchor_b: tuple[float, float] = (np.nan, np.nan)

    @property
    def dense_ids(self) -> list[str]:
        """Ids of the dense corridor's traces."""
        return [str(t.get("id", "")) for t in self.dense]

    @property
    def sparse_ids(self) -> list[str]:
        """Ids of the sparse alternative's traces."""
        return [str(t.get("id", "")) for t in self.sparse]


def anchors(trajectories: list[dict], radius: float, min_support: int = 1) -> np.ndarray:
    """(M, 2) centres of the trajectories' end points, greedily merged within ``radius``.

    Only centres where at least ``min_support`` end points fall (places trips start or end).
    """
    ends = [np.asarray(t["xy"], np.float64)[[0, -1]] for t in trajectories if len(t["xy"]) >= 2]
    if not ends:
        return np.zeros((0, 2))
    pts = np.concatenate(ends)
    centres: list[list[np.ndarray]] = []
    for p in pts:
        for c in centres:
            if np.hypot(*(np.mean(c, axis=0) - p)) <= radius:
                c.append(p)
                break
        else:
            centres.append([p])
    return np.asarray([np.mean(c, axis=0) for c in centres if len(c) >= min_support]).reshape(-1, 2)


def section_between(xy: np.ndarray, a: np.ndarray, b: np.ndarray, radius: float) -> np.ndarray | None:
    """The shortest piece of a polyline from within ``radius`` of ``a`` to within it of ``b``.

    Oriented from a to b; None when the polyline does not pass near both.
    """
    xy = np.asarray(xy, np.float64)
    ia = np.flatnonzero(np.hypot(*(xy - a).T) <= radius)
    ib = np.flatnonzero(np.hypot(*(xy - b).T) <= radius)
    if ia.size == 0 or ib.size == 0:
        return None
    s = cumulative_length(xy)
    gap = np.abs(s[ib][None, :] - s[ia][:, None])
    i, j = np.unravel_index(int(np.argmin(gap)), gap.shape)
    i, j = int(ia[i]), int(ib[j])
    sec = xy[i : j + 1] if i <= j else xy[j : i + 1][::-1]
    return sec.copy() if len(sec) >= 2 else None


def _passes_other_anchor(xy: np.ndarray, ends: np.ndarray, skip: tuple[int, int], radius: float) -> bool:
    """True when a section passes within ``radius`` of an anchor other than its own two."""
    for k, c in enumerate(ends):
        if k not in skip and (np.hypot(*(xy - c).T) <= radius).any():
            return True
    return False


def endpoint_groups(
    trajectories: list[dict], radius: float, max_stretch: float = 2.0, min_support: int = 3,
    through_anchors: bool = False,
) -> list[list[dict]]:
    """Per anchor pair (A, B) at least 2 radii apart: the traces' sections from A to B.

    Anchors need ``min_support`` trace ends. Sections longer than ``max_stretch`` times the
    group's shortest one are dropped (a trace that wanders off and back between A and B is not
    a way from A to B). With ``through_anchors`` sections through a third anchor are dropped too
    (A -> B -> C is then only A-B and B-C); off by default, as traces split by GPS gaps leave
    spurious anchors along real corridors. Each section keeps its trace's properties; ``xy`` is
    the section, ``anchors`` the pair.
    """
    ends = anchors(trajectories, radius, min_support)
    groups = []
    for ai in range(len(ends)):
        for bi in range(ai + 1, len(ends)):
            a, b = ends[ai], ends[bi]
            if np.hypot(*(a - b)) < 2 * radius:
                continue
            g = []
            for t in trajectories:
                sec = section_between(t["xy"], a, b, radius)
                if sec is not None and not (through_anchors and _passes_other_anchor(sec, ends, (ai, bi), radius)):
                    g.append({**t, "xy": sec, "anchors": (a.tolist(), b.tolist())})
            if len(g) < 2:
                continue
            lengths = np.asarray([polyline_length(x["xy"]) for x in g])
            g = [x for x, length in zip(g, lengths) if length <= max_stretch * lengths.min()]
            if len(g) >= 2:
                groups.append(g)
    return groups


def frechet_matrix(trajs: list[dict], step: float) -> np.ndarray:
    """Pairwise discrete Frechet distances of traces resampled at ``step``."""
    pts = [resample_by_arclength(t["xy"], step) for t in trajs]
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
    max_stretch: float = 2.0,
    min_support: int = 3,
) -> list[CorridorPair]:
    """Dense-corridor / sparse-alternative pairs among a scene's trajectories (world metres)."""
    out = []
    for gi, group in enumerate(endpoint_groups(trajectories, endpoint_radius_m, max_stretch, min_support)):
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
        a, b = group[0]["anchors"]
        out.append(CorridorPair(scene, f"{scene}_p{gi}", [group[i] for i in di], [group[i] for i in si], sep,
                                tuple(a), tuple(b)))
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
            "scene": p.scene, "pair_id": p.pair_id, "method": method, "a_x": p.anchor_a[0], "a_y": p.anchor_a[1],
            "b_x": p.anchor_b[0], "b_y": p.anchor_b[1], "n_dense": len(p.dense),
            "n_sparse": len(p.sparse), "separation_m": p.separation_m, "t_dense": td, "t_sparse": ts,
            "delta": td - ts,
        })
    return rows


def corridor_summary(rows: list[dict], reference: str | None = None) -> list[dict]:
    """Per method: mean +- std (and standard error) of T_dense, T_sparse and Delta.

    Also the share of pairs with Delta > 0, and with ``reference`` (a method name) the paired difference
    Delta - Delta_reference over the pairs both scored: its mean, standard error and the share
    of pairs where the method's Delta is larger. Pairing removes the pair-to-pair spread (some
    alternatives are much worse than others for every costmap), which dominates the std.
    """
    ref = {r["pair_id"]: r["delta"] for r in rows if r["method"] == reference and math.isfinite(r["delta"])}
    out = []
    for m in dict.fromkeys(r["method"] for r in rows):
        mine = [r for r in rows if r["method"] == m and math.isfinite(r["delta"])]
        if not mine:
            continue
        rec = {"method": m, "n_pairs": len(mine)}
        for k in ("t_dense", "t_sparse", "delta"):
            v = np.asarray([r[k] for r in mine])
            rec[f"{k}_mean"], rec[f"{k}_std"] = float(v.mean()), float(v.std())
        rec["delta_se"] = rec["delta_std"] / math.sqrt(len(mine))
        rec["share_delta_positive"] = float(np.mean([r["delta"] > 0 for r in mine]))
        if reference is not None and m != reference:
            diff = np.asarray([r["delta"] - ref[r["pair_id"]] for r in mine if r["pair_id"] in ref])
            if diff.size:
                rec["reference"] = reference
                rec["delta_vs_ref_mean"] = float(diff.mean())
                rec["delta_vs_ref_se"] = float(diff.std() / math.sqrt(diff.size))
                rec["share_beats_ref"] = float(np.mean(diff > 0))
        out.append(rec)
    return out


def corridor_markdown(summary: list[dict]) -> str:
    """The corridor summary as a Markdown table (empty string when no pair was found)."""
    if not summary:
        return ""
    ref = next((s["reference"] for s in summary if "reference" in s), None)
    head = "| method | pairs | T dense | T sparse | Delta (± s.e.) | Delta > 0 |"
    if ref:
        head += f" Delta - Delta({ref}) (± s.e.) | beats {ref} |"
    lines = ["Dense corridor vs sparse alternative (Delta = T_dense - T_sparse, mean over pairs)", "", head,
             "|" + "---|" * (head.count("|") - 1)]
    for s in summary:
        line = (f"| {s['method']} | {s['n_pairs']} | {s['t_dense_mean']:.3f} | {s['t_sparse_mean']:.3f} | "
                f"{s['delta_mean']:+.4f} ± {s['delta_se']:.4f} | {s['share_delta_positive']:.2f} |")
        if ref:
            if "delta_vs_ref_mean" in s:
                line += f" {s['delta_vs_ref_mean']:+.4f} ± {s['delta_vs_ref_se']:.4f} | {s['share_beats_ref']:.2f} |"
            else:
                line += " ref | - |"
        lines.append(line)
    return "\n".join(lines) + "\n"
