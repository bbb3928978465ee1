"""Summary statistics: mean +- std, pairwise win rate (ties half) and Wilcoxon vs the best baseline."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import wilcoxon

from lightning_trav.benchmark.protocol import TrajectoryResult
from lightning_trav.benchmark.stats import best_baseline, paired_wilcoxon, summarize, win_rate


def _rows(d: dict[str, list[float]], status: dict[tuple[str, int], str] | None = None) -> list[TrajectoryResult]:
    out = []
    for m, vals in d.items():
        for i, v in enumerate(vals):
            st = (status or {}).get((m, i), "ok")
            out.append(TrajectoryResult("s", f"t{i}", m, st, d_frechet_m=v if st == "ok" else math.nan,
                                        r_cost=1.0, r_dist=1.0 + 0.1 * i, planning_time_s=0.01))
    return out


def test_summary_numbers():
    rng = np.random.default_rng(0)
    learned = rng.uniform(1, 3, 12)
    geo = learned + rng.uniform(0.5, 2.0, 12)
    height = geo + 1.0
    uniform = np.full(12, 0.5)  # the sanity row may even win; it never becomes the reference
    rows = _rows({"learned": list(learned), "geometric": list(geo), "height": list(height), "uniform": list(uniform)},
                 status={("height", 3): "unreachable"})
    kinds = {"learned": "learned", "geometric": "baseline", "height": "baseline", "uniform": "sanity"}
    summary, best = summarize(rows, kinds)
    assert best == "geometric" == best_baseline(rows, kinds)
    by = {s["method"]: s for s in summary}
    assert by["learned"]["d_frechet_m_mean"] == pytest.approx(learned.mean())
    assert by["learned"]["d_frechet_m_std"] == pytest.approx(learned.std())
    assert by["height"]["n_ok"] == 11 and by["height"]["n_unreachable"] == 1
    assert by["height"]["d_frechet_m_mean"] == pytest.approx(np.delete(height, 3).mean())
    assert by["learned"]["wilcoxon_p_vs_best_baseline"] == pytest.approx(wilcoxon(learned, geo).pvalue)
    assert by["learned"]["n_paired"] == 12 and by["height"]["n_paired"] == 11
    assert math.isnan(by["geometric"]["wilcoxon_p_vs_best_baseline"])
    # win rate against the reference (geometric), pairwise: learned is closer on all 12 queries,
    # height on none of the 11 it planned; the reference has none of its own
    assert by["uniform"]["win_rate"] == pytest.approx(1.0) and by["learned"]["win_rate"] == 1.0
    assert by["height"]["win_rate"] == 0.0 and math.isnan(by["geometric"]["win_rate"])


def test_win_rate_counts_ties_half():
    assert win_rate(np.array([1.0, 2.0, 3.0, 1.0]), np.array([1.0, 3.0, 2.0, 2.0])) == pytest.approx(2.5 / 4)
    assert math.isnan(win_rate(np.array([]), np.array([])))


def test_win_rates_are_pairwise_against_the_reference():
    rows = _rows({"geo": [2.0, 2.0, 2.0, 2.0], "learned": [1.0, 2.0, 3.0, 1.0], "height": [3.0, 3.0, 1.0, 2.0]},
                 status={("height", 0): "unreachable"})
    kinds = {"geo": "baseline", "learned": "learned", "height": "baseline"}
    by = {s["method"]: s for s in summarize(rows, kinds)[0]}
    assert by["learned"]["win_rate"] == pytest.approx((1 + 0.5 + 0 + 1) / 4) and by["learned"]["n_paired"] == 4
    assert by["height"]["win_rate"] == pytest.approx((0 + 1 + 0.5) / 3) and by["height"]["n_paired"] == 3


def test_adding_a_method_leaves_the_other_rows_unchanged():
    rng = np.random.default_rng(1)
    base = {"geo": list(rng.uniform(2, 4, 10)), "learned": list(rng.uniform(1, 4, 10)),
            "height": list(rng.uniform(3, 5, 10))}
    kinds = {"geo": "baseline", "learned": "learned", "height": "baseline"}
    before = {s["method"]: s for s in summarize(_rows(base), kinds)[0]}
    # a row that beats every method on every query, and one that plans only some of them
    more = {**base, "truth": [0.1] * 10, "partial": list(rng.uniform(0, 5, 10))}
    status = {("partial", i): "unreachable" for i in range(0, 10, 3)}
    after = {s["method"]: s for s in summarize(_rows(more, status), {**kinds, "truth": "oracle",
                                                                     "partial": "learned"})[0]}
    for m, s in before.items():
        assert after[m] == pytest.approx(s, nan_ok=True), m
    assert after["truth"]["win_rate"] == 1.0


def test_wilcoxon_edge_cases():
    assert math.isnan(paired_wilcoxon(np.array([1.0]), np.array([2.0])))
    assert paired_wilcoxon(np.ones(5), np.ones(5)) == 1.0


def test_median_is_reported():
    rows = _rows({"a": [1.0, 2.0, 10.0], "b": [1.0, 1.0, 1.0]})
    summary, _ = summarize(rows, {"a": "baseline", "b": "baseline"})
    assert summary[0]["d_frechet_m_median"] == 2.0


def test_oracle_and_sanity_rows_are_never_the_reference():
    rows = _rows({"truth": [0.1, 0.2, 0.1], "uniform": [0.5, 0.5, 0.5], "geo": [2.0, 3.0, 1.0], "ext": [4.0, 4.0, 4.0]})
    kinds = {"truth": "oracle", "uniform": "sanity", "geo": "baseline", "ext": "external"}
    summary, best = summarize(rows, kinds)
    assert best == "geo"
    assert {s["method"]: s["n_paired"] for s in summary} == {"truth": 3, "uniform": 3, "geo": 0, "ext": 3}


def test_ablation_and_oracle_rows_never_become_the_reference():
    rows = _rows({"geometric": [5.0, 6.0], "height": [7.0, 8.0], "priors": [1.0, 1.0], "truth": [0.5, 0.5]})
    kinds = {"geometric": "baseline", "height": "baseline", "priors": "ablation", "truth": "oracle"}
    assert best_baseline(rows, kinds) == "geometric"
    assert best_baseline(rows, {**kinds, "priors": "baseline"}) == "priors"
