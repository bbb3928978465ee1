"""Summary statistics of benchmark rows: mean +- std, win rate and paired Wilcoxon vs the best baseline.

Two route figures per method: d_F@K (``d_frechet_m``, the closest of the K candidates: the
paper's protocol) and d_F@1 (``d_frechet_1_m``, the cheapest candidate: the route the robot
drives). For each of the two:

* mean and population std (ddof=0) over trajectories, NaN values ignored (the table's ``±`` is
  this std: the spread of the queries, not a standard error of the mean);
* the reference of that figure: the baseline or external method with the smallest mean;
* win rate against the reference, pairwise: over the trajectories both the method and the
  reference planned, the share where the method's d_F is smaller (ties count half). A method's
  figures depend on its own rows and the reference's only, so adding a row changes no other
  row's (unless the added row is a baseline that becomes the reference);
* Wilcoxon signed-rank (two-sided, scipy.stats.wilcoxon) of the same paired d_F.
* gap closed (``gap_closed``): (geometric - method) / (geometric - oracle) of the mean over the
  trajectories all three planned: 0 = no better than the hand-tuned geometric costmap, 1 = as
  good as the true cost, < 0 = worse than geometric.
"""

from __future__ import annotations

import math
import warnings
from collections import defaultdict

import numpy as np
from scipy.stats import wilcoxon

from lightning_trav.benchmark.protocol import TrajectoryResult

METRICS = ("d_frechet_m", "d_frechet_1_m", "r_cost", "r_dist")
# Summary table columns, in order (README documents each one). Suffix _1: of d_F@1.
SUMMARY_COLUMNS = (
    "method", "kind", "n_trajectories", "n_ok", "n_unreachable", "n_snap_failed", "n_candidates_mean",
    "n_distinct_mean", "d_frechet_m_mean", "d_frechet_m_std", "d_frechet_m_median", "d_frechet_1_m_mean",
    "d_frechet_1_m_std", "d_frechet_1_m_median", "r_cost_mean", "r_cost_std", "r_dist_mean", "r_dist_std",
    "planning_time_s_mean", "win_rate", "n_paired", "wilcoxon_p_vs_best_baseline", "win_rate_1", "n_paired_1",
    "wilcoxon_p_1_vs_best_baseline", "gap_closed_1", "gap_closed",
)
GEOMETRIC = "geometric"  # the reference of the gap: the per-site tuned geometric costmap
# Kinds that compete for "best baseline"; learned models, the sanity and ablation rows (the
# loss's priors as a costmap) and oracles do not.
BASELINE_KINDS = ("baseline", "external")


def _mean_std(v: list[float]) -> tuple[float, float]:
    a = np.asarray([x for x in v if math.isfinite(x)], np.float64)
    if a.size == 0:
        return math.nan, math.nan
    return float(a.mean()), float(a.std())


def paired_wilcoxon(a: np.ndarray, b: np.ndarray) -> float:
    """Two-sided Wilcoxon signed-rank p-value of paired samples; NaN if undefined (n < 2)."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    if a.size < 2:
        return math.nan
    d = a - b
    if np.allclose(d, 0.0, atol=1e-12):
        return 1.0  # identical routes: no evidence of a difference
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # small-sample / ties notes from scipy
        return float(wilcoxon(a, b, zero_method="wilcox", alternative="two-sided").pvalue)


def d_frechet_table(
    rows: list[TrajectoryResult], metric: str = "d_frechet_m"
) -> dict[tuple[str, str], dict[str, float]]:
    """(scene, trajectory id) -> {method: d_F} over rows with status ok (``metric``: d_F@K or d_F@1)."""
    out: dict[tuple[str, str], dict[str, float]] = defaultdict(dict)
    for r in rows:
        v = getattr(r, metric)
        if r.ok and math.isfinite(v):
            out[(r.scene, r.trajectory_id)][r.method] = v
    return out


def win_rate(a: np.ndarray, b: np.ndarray, tol: float = 1e-9) -> float:
    """Share of pairs where ``a`` is smaller than ``b`` (closer to the drive), ties (within ``tol``) half."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    if a.size == 0:
        return math.nan
    wins = (a < b - tol).sum() + 0.5 * (np.abs(a - b) <= tol).sum()
    return float(wins / a.size)


def best_baseline(rows: list[TrajectoryResult], kinds: dict[str, str], metric: str = "d_frechet_m") -> str | None:
    """The baseline (or external) method with the smallest mean ``metric`` (d_F@K by default), or None."""
    means = {}
    for m, k in kinds.items():
        if k in BASELINE_KINDS:
            mu, _ = _mean_std([getattr(r, metric) for r in rows if r.method == m and r.ok])
            if math.isfinite(mu):
                means[m] = mu
    return min(means, key=means.get) if means else None


def paired_vs(table: dict, m: str, ref: str | None) -> tuple[int, float, float]:
    """(n paired, win rate, Wilcoxon p) of method ``m`` against ``ref`` over trajectories both planned.

    NaN figures (and n 0) for the reference itself or when there is none.
    """
    if ref is None or m == ref:
        return 0, math.nan, math.nan
    pairs = np.asarray([(per[m], per[ref]) for per in table.values() if m in per and ref in per], np.float64)
    if pairs.size == 0:
        return 0, math.nan, math.nan
    return len(pairs), win_rate(pairs[:, 0], pairs[:, 1]), paired_wilcoxon(pairs[:, 0], pairs[:, 1])


def gap_closed(
    rows: list[TrajectoryResult], kinds: dict[str, str], metric: str = "d_frechet_m", reference: str = GEOMETRIC
) -> dict[str, float]:
    """Per method: the share of the geometric -> oracle gap of mean ``metric`` it closes.

    (geometric - method) / (geometric - oracle) of the mean ``metric`` over the trajectories the
    method, ``reference`` and the oracle (the first method of kind "oracle") all planned: the
    oracle plans on the unconstrained true cost and may plan queries the others cannot, so the
    table's per-method means are not comparable for this. 1 = as close to the driven routes as
    the true cost, 0 = as the geometric costmap, negative = farther. NaN when there is no
    ``reference`` or oracle, no common trajectory, or no gap (equal means).
    """
    table = d_frechet_table(rows, metric)
    oracle = next((m for m, k in kinds.items() if k == "oracle"), None)
    out = {}
    for m in kinds:
        common = [per for per in table.values() if m in per and reference in per and oracle in per]
        if not common:
            out[m] = math.nan
            continue
        mine, geo, ora = (float(np.mean([per[k] for per in common])) for k in (m, reference, oracle))
        out[m] = (geo - mine) / (geo - ora) if abs(geo - ora) > 1e-12 else math.nan
    return out


def summarize(rows: list[TrajectoryResult], kinds: dict[str, str]) -> tuple[list[dict], str | None]:
    """One summary dict per method (SUMMARY_COLUMNS) and the name of the best baseline by d_F@K.

    The d_F@1 columns are paired against ``best_baseline(rows, kinds, "d_frechet_1_m")``.
    """
    methods = list(kinds)
    refs = {m: best_baseline(rows, kinds, m) for m in ("d_frechet_m", "d_frechet_1_m")}
    tables = {m: d_frechet_table(rows, m) for m in refs}
    out = []
    for m in methods:
        mine = [r for r in rows if r.method == m]
        ok = [r for r in mine if r.ok]
        row: dict = {
            "method": m,
            "kind": kinds[m],
            "n_trajectories": len(mine),
            "n_ok": len(ok),
            "n_unreachable": sum(r.status == "unreachable" for r in mine),
            "n_snap_failed": sum(r.status == "snap_failed" for r in mine),
            "n_candidates_mean": _mean_std([float(r.n_candidates) for r in ok])[0],
            "n_distinct_mean": _mean_std([float(r.n_distinct) for r in ok])[0],
        }
        for metric in METRICS:
            row[f"{metric}_mean"], row[f"{metric}_std"] = _mean_std([getattr(r, metric) for r in ok])
        for metric in refs:
            d = [getattr(r, metric) for r in ok if math.isfinite(getattr(r, metric))]
            row[f"{metric}_median"] = float(np.median(d)) if d else math.nan
        row["planning_time_s_mean"], _ = _mean_std([r.planning_time_s for r in ok])
        row["n_paired"], row["win_rate"], row["wilcoxon_p_vs_best_baseline"] = paired_vs(
            tables["d_frechet_m"], m, refs["d_frechet_m"])
        row["n_paired_1"], row["win_rate_1"], row["wilcoxon_p_1_vs_best_baseline"] = paired_vs(
            tables["d_frechet_1_m"], m, refs["d_frechet_1_m"])
        out.append(row)
    for metric, col in (("d_frechet_1_m", "gap_closed_1"), ("d_frechet_m", "gap_closed")):
        for row, g in zip(out, gap_closed(rows, kinds, metric).values(), strict=True):
            row[col] = g
    return out, refs["d_frechet_m"]
