"""The penalised searches' sharpened heuristic (Adaptive A*): admissible, and the same routes and costs."""

from __future__ import annotations

import numpy as np
import pytest

from lightning_trav.planning import alternatives, distinct_alternatives
from lightning_trav.planning.alternatives import _stamp_penalty, _tighten
from lightning_trav.planning.grid_search import H_FIELD, SearchSpace, _trace, cells_of, run_search
from lightning_trav.planning.path import traversal_weights

from .test_bucket_field import island_map

LW = 0.05


def test_sharpened_field_stays_below_the_next_penalised_cost_to_go():
    c = island_map(7, quantised=False)
    c[c >= 1.0] = np.where(np.random.default_rng(0).random(np.count_nonzero(c >= 1.0)) < 0.3, 1.0, 0.5)
    w = traversal_weights(c, 1.0)
    free = np.flatnonzero(np.isfinite(w))
    si, ti = int(free[0]), int(free[-1])
    to_goal, tree, _ = run_search(w, c.shape, ti, -1, length_weight=LW)
    best = cells_of(_trace(tree, ti, si)[::-1].copy(), c.shape[1])
    bump = np.zeros(c.shape)
    _stamp_penalty(bump, best[:, 0], best[:, 1], 10.0)
    sharp = to_goal.copy()
    space = SearchSpace(c.shape)
    strength = 0.2
    for _ in range(4):  # penalties only grow from one search to the next, as in distinct_alternatives
        g, parent, _ = run_search(w, c.shape, si, ti, length_weight=LW, hmode=H_FIELD, hfield=sharp, hskip=to_goal,
                                  bump=bump, strength=strength, space=space)
        exact, _, _ = run_search(w, c.shape, si, ti, length_weight=LW, bump=bump, strength=strength)  # Dijkstra
        assert g[ti] == pytest.approx(exact[ti], rel=1e-12)  # the sharpened A* is still exact
        route = cells_of(_trace(parent, si, ti), c.shape[1])
        _tighten(sharp, g, space.pos, space.touched, space.n_touched, g[ti])
        space.reset()
        _stamp_penalty(bump, route[:, 0], route[:, 1], 10.0)
        strength *= 2.0
        # The exact penalised cost-to-go of the next problem (edges are symmetric: a Dijkstra from the goal).
        to_goal_next, _, _ = run_search(w, c.shape, ti, -1, length_weight=LW, bump=bump, strength=strength)
        reach = np.isfinite(to_goal_next)
        assert np.all(sharp[reach] <= to_goal_next[reach] * (1 + 1e-12))
        assert np.any(sharp[reach] > to_goal[reach] + 1e-6)  # and it did sharpen the field


@pytest.mark.parametrize("seed", range(12))
def test_routes_and_costs_as_with_the_plain_field(seed, monkeypatch):
    quantised = seed % 3 == 0
    c = island_map(seed + 40, quantised).astype(np.float32)
    free = np.argwhere(c < 1.0)
    start, goal = tuple(free[0]), tuple(free[-1])
    kw = {"length_weight": LW, "buffer": 4.0}
    sharp = distinct_alternatives(c, start, goal, 4, **kw)
    monkeypatch.setattr(alternatives, "_tighten", lambda *a: None)  # the heuristic stays the unpenalised field
    plain = distinct_alternatives(c, start, goal, 4, **kw)
    assert len(sharp) == len(plain)
    assert all(a.cost == pytest.approx(b.cost, rel=1e-9) for a, b in zip(sharp, plain))
    if not quantised:  # no exactly tied routes: the same cells
        assert all(np.array_equal(a.cells, b.cells) for a, b in zip(sharp, plain))
