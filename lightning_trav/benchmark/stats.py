"""Summary statistics of benchmark rows: mean +- std, win rate, paired Wilcoxon vs the best baseline.

* mean and population std (ddof=0) over trajectories per metric, NaN values ignored;
* win rate: over trajectories every method planned (status ok for all), the share where the
  method's d_F is the smallest (ties split evenly between the tied methods);
* Wilcoxon signed-rank (two-sided, scipy.stats.wilcoxon) of paired d_F against the best
  baseline = the baseline or external method with the smallest mean d_F, over trajectories
  both methods planned.
"""

from __future__ import annotations

import math
import warnings
from collections import defaultdict

import numpy as np
from scipy.stats import wilcoxon

from lightning_trav.benchmark.protocol import TrajectoryResult

METRICS = ("d_frechet_m", "r_cost", "r_dist")
# Summary table columns, in order (README documents each one).
SUMMARY_COLUMNS = (
    "method", "kind", "n_trajectories", "n_ok", "n_unreachable", "n_snap_failed",
    "d_frechet_m_mean", "d_frechet_m_std", "d_frechet_m_median", "r_cost_mean", "r_cost_std", "r_dist_mean", "r_dist_std",
    "planning_time_s_mean", "win_rate", "n_paired", "wilcoxon_p_vs_best_baseline",
)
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


def d_frechet_table(rows: list[TrajectoryResult]) -> dict[tuple[str, str], dict[str, float]]:
    """(scene, trajectory id) -> {method: d_F} over rows with status ok."""
    out: dict[tuple[str, str], dict[str, float]] = defaultdict(dict)
    for r in rows:
        if r.ok and math.isfinite(r.d_frechet_m):
            out[(r.scene, r.trajectory_id)][r.method] = r.d_frechet_m
    return out


def win_rates(rows: list[TrajectoryResult], methods: list[str]) -> dict[str, float]:
    """Share of trajectories (planned by every method) where each method has the smallest d_F."""
    table = d_frechet_table(rows)
    wins = dict.fromkeys(methods, 0.0)
    n = 0
    for per in table.values():
        if not all(m in per for m in methods):
            continue
        n += 1
        best = min(per[m] for m in methods)
        tied = [m for m in methods if per[m] <= best + 1e-9]
        for m in tied:
            wins[m] += 1.0 / len(tied)
    return {m: (wins[m] / n if n else math.nan) for m in methods}


def best_baseline(rows: list[TrajectoryResult], kinds: dict[str, str]) -> str | None:
    """The baseline (or external) method with the smallest mean d_F, or None."""
    means = {}
    for m, k in kinds.items():
        if k in BASELINE_KINDS:
            mu, _ = _mean_std([r.d_frechet_m for r in rows if r.method == m and r.ok])
            if math.isfinite(mu):
                means[m] = mu
    return min(means, key=means.get) if means else None


def summarize(rows: list[TrajectoryResult], kinds: dict[str, str]) -> tuple[list[dict], str | None]:
    """One summary dict per method (SUMMARY_COLUMNS) and the name of the best baseline."""
    methods = list(kinds)
    wr = win_rates(rows, methods)
    ref = best_baseline(rows, kinds)
    table = d_frechet_table(rows)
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
        }
        for metric in METRICS:
            row[f"{metric}_mean"], row[f"{metric}_std"] = _mean_std([getattr(r, metric) for r in ok])
        d = [r.d_frechet_m for r in ok if math.isfinite(r.d_frechet_m)]
        row["d_frechet_m_median"] = float(np.median(d)) if d else math.nan
        row["planning_time_s_mean"], _ = _mean_std([r.planning_time_s for r in ok])
        row["win_rate"] = wr[m]
        if ref is None or m == ref:
            row["n_paired"], row["wilcoxon_p_vs_best_baseline"] = 0, math.nan
        else:
            pairs = [(per[m], per[ref]) for per in table.values() if m in per and ref in per]
            a = np.asarray([p[0] for p in pairs])
            b = np.asarray([p[1] for p in pairs])
            row["n_paired"] = len(pairs)
            row["wilcoxon_p_vs_best_baseline"] = paired_wilcoxon(a, b)
        out.append(row)
    return out, ref
