"""Summary statistics: mean +- std, pairwise win rate (ties half) and Wilcoxon vs the best baseline."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import wilcoxon

from lightning_trav.benchmark.protocol import TrajectoryResult
from lightning_trav.benchmark.stats import best_baseline, gap_closed, paired_wilcoxon, summarize, win_rate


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


def _rows_1(d: dict[str, list[float]]) -> list[TrajectoryResult]:
    """Rows with d_F@1 = d_F@K = the given value (NaN: not planned)."""
    return [TrajectoryResult("s", f"t{i}", m, "ok" if math.isfinite(v) else "unreachable", d_frechet_m=v,
                             d_frechet_1_m=v, r_cost=1.0, r_dist=1.0, planning_time_s=0.01)
            for m, vals in d.items() for i, v in enumerate(vals)]


KINDS = {"learned": "learned", "priors": "ablation", "geometric": "baseline", "truth": "oracle"}


def test_gap_closed_from_given_rows():
    nan = math.nan
    rows = _rows_1({  # the oracle also plans t3, which the constrained methods cannot: left out
        "learned": [40.0, 36.8, 38.4, nan], "priors": [32.6, 32.6, 32.6, nan],
        "geometric": [29.2, 29.2, 29.2, nan], "truth": [19.2, 19.2, 19.2, 5.0],
    })
    for metric in ("d_frechet_1_m", "d_frechet_m"):
        g = gap_closed(rows, KINDS, metric)
        assert g["geometric"] == 0.0 and g["truth"] == 1.0
        assert g["learned"] == pytest.approx((29.2 - 38.4) / (29.2 - 19.2))  # -0.92: worse than geometric
        assert g["priors"] == pytest.approx(-0.34)
    # no oracle, or no gap: undefined, never a division by zero
    assert all(math.isnan(v) for v in gap_closed(rows, {**KINDS, "truth": "baseline"}).values())
    flat = _rows_1({"learned": [1.0, 2.0], "geometric": [3.0, 3.0], "truth": [3.0, 3.0]})
    assert all(math.isnan(v) for v in gap_closed(flat, {"learned": "learned", "geometric": "baseline",
                                                         "truth": "oracle"}).values())


def test_summary_has_the_gap_closed_columns():
    rows = _rows_1({"learned": [2.0, 4.0], "geometric": [4.0, 6.0], "truth": [1.0, 2.0]})
    summary, _ = summarize(rows, {"learned": "learned", "geometric": "baseline", "truth": "oracle"})
    by = {s["method"]: s for s in summary}
    assert by["learned"]["gap_closed"] == pytest.approx((5.0 - 3.0) / (5.0 - 1.5))
    assert by["learned"]["gap_closed_1"] == pytest.approx((5.0 - 3.0) / (5.0 - 1.5))
    assert by["truth"]["gap_closed"] == 1.0 and by["geometric"]["gap_closed"] == 0.0
