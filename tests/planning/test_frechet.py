"""Discrete Frechet distance: equal to an independent DP (tests/planning/oracle.py), and hand-made cases."""

from __future__ import annotations

import numpy as np
import pytest

from lightning_trav.planning import frechet
from lightning_trav.planning.frechet_distance import frechet_reference

from .oracle import frechet_dp


def test_equals_dp_on_random_curves():
    rng = np.random.default_rng(0)
    for _ in range(300):
        n, m = rng.integers(1, 15, 2)
        p = rng.normal(size=(n, 2)) * rng.uniform(0.1, 100)
        q = rng.normal(size=(m, 2)) * rng.uniform(0.1, 100)
        assert frechet(p, q) == frechet_dp(p, q)
        assert frechet(q, p) == frechet(p, q)
        assert frechet_reference(p, q) == frechet_dp(p, q)  # the benchmark's reference, too


def test_equals_dp_on_longer_random_walks():
    rng = np.random.default_rng(1)
    p = np.cumsum(rng.normal(size=(120, 2)), axis=0)
    q = np.cumsum(rng.normal(size=(95, 2)), axis=0)
    assert frechet(p, q) == frechet_dp(p, q)


def test_oracle_hand_cases():
    # The oracle itself on cases worked by hand, so a wrong oracle cannot pass the comparisons.
    assert frechet_dp(np.array([[0.0, 0.0]]), np.array([[3.0, 4.0]])) == 5.0
    p = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    assert frechet_dp(p, np.array([[0.0, 1.0], [2.0, 1.0]])) == pytest.approx(np.sqrt(2.0))
    assert frechet_dp(p, p[::-1]) == 2.0  # reversed: the ends must meet
    # a detour: q goes up 3 and back; the best coupling holds p's middle point against it
    q = np.array([[0.0, 0.0], [1.0, 3.0], [2.0, 0.0]])
    assert frechet_dp(p, q) == 3.0 and frechet_dp(q, p) == 3.0


def test_hand_cases():
    line = np.stack([np.arange(10.0), np.zeros(10)], axis=1)
    assert frechet(line, line) == 0.0
    assert frechet(line, line + [3.0, 4.0]) == 5.0
    # Resampling a curve moves its discrete distance by at most half the spacing.
    assert frechet(line, line[::2]) == 1.0
    # Reversed direction: the ends must match, so the distance is the full length.
    assert frechet(line, line[::-1]) == 9.0
    assert frechet(np.array([[0.0], [2.0]]), np.array([[1.0]])) == 1.0


def test_bad_input():
    with pytest.raises(ValueError):
        frechet(np.zeros((0, 2)), np.zeros((3, 2)))
    with pytest.raises(ValueError):
        frechet(np.zeros((3, 2)), np.zeros((3, 3)))
    with pytest.raises(ValueError):
        frechet(np.array([[np.nan, 0.0]]), np.zeros((3, 2)))


def test_pruned_band_is_exact_on_similar_curves():
    # A route and a noisy, differently sampled copy: the case the upper-bound pruning speeds up.
    rng = np.random.default_rng(2)
    for _ in range(40):
        heading = np.cumsum(rng.normal(0, 0.3, 150))
        base = np.cumsum(np.stack([np.cos(heading), np.sin(heading)], axis=1), axis=0)
        n, m = rng.integers(5, 150, 2)
        p = base[np.sort(rng.choice(150, n, replace=False))] + rng.normal(0, 0.5, (n, 2))
        q = base[np.sort(rng.choice(150, m, replace=False))] + rng.normal(0, 0.5, (m, 2))
        assert frechet(p, q) == frechet_dp(p, q)


def test_pruning_bound_matches_unpruned_sweep():
    from lightning_trav.planning.frechet_distance import _frechet_sq

    rng = np.random.default_rng(3)
    p = np.cumsum(rng.normal(size=(400, 2)), axis=0)
    q = p[::2] + rng.normal(0, 1.0, (200, 2))
    pr = p[::-1]
    args = (pr[:, 0].copy(), pr[:, 1].copy(), q[:, 0].copy(), q[:, 1].copy())
    assert np.sqrt(_frechet_sq(*args, np.inf)) == frechet(p, q)
