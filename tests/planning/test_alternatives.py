"""Distinct alternatives: the criterion, true costs, competitiveness, and plan_routes."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter

from lightning_trav import InputError
from lightning_trav.planning import (
    are_distinct,
    astar,
    distinct_alternatives,
    max_pairwise_overlap,
    overlap_share,
    path_cost,
    plan_routes,
    yen_k_shortest,
)

LW = 0.05


def terrain(n: int = 160, seed: int = 0) -> np.ndarray:
    """Smooth random terrain cost in [0, 0.9] with a few lethal blobs."""
    rng = np.random.default_rng(seed)
    c = gaussian_filter(rng.random((n, n)), 6)
    c = 0.9 * (c - c.min()) / (c.max() - c.min())
    c[gaussian_filter(rng.random((n, n)), 3) > 0.56] = 1.0
    return c.astype(np.float32)


def test_overlap_share_hand_cases():
    a = np.stack([np.zeros(11, int), np.arange(11)], axis=1)
    b = a + [3, 0]
    assert overlap_share(a, b, 2) == 0.0
    assert overlap_share(a, b, 3) == 1.0
    c = np.concatenate([a[:5], np.stack([np.full(6, 9), np.arange(5, 11)], axis=1)])
    assert overlap_share(c, a, 1) == pytest.approx(5 / 11)
    assert max_pairwise_overlap([a, b], 3) == 1.0
    assert not are_distinct([a, b], buffer=3, max_overlap=0.5)
    assert are_distinct([a, b], buffer=2, max_overlap=0.0)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_distinct_mode_meets_its_criterion(seed):
    c = terrain(seed=seed)
    start, goal = (5, 5), (150, 152)
    c[start] = c[goal] = 0.2
    kw = {"length_weight": LW, "buffer": 6.0, "max_overlap": 0.5, "max_stretch": 0.5}
    routes = distinct_alternatives(c, start, goal, k=4, **kw)
    best = astar(c, start, goal, length_weight=LW)
    assert len(routes) >= 2
    assert routes[0].cost == pytest.approx(best.cost, abs=1e-9)
    assert are_distinct(routes, buffer=6.0, max_overlap=0.5)
    costs = [p.cost for p in routes]
    assert costs == sorted(costs)
    for p in routes:
        assert tuple(p.cells[0]) == start and tuple(p.cells[-1]) == goal
        assert np.all(c[p.cells[:, 0], p.cells[:, 1]] < 1.0)
        assert p.cost == path_cost(c, p.cells, length_weight=LW)  # TRUE cost, not penalised
        assert p.cost <= 1.5 * best.cost + 1e-9
    # Exact Yen's routes on the same map are near-duplicates: the criterion tells them apart.
    assert not are_distinct(yen_k_shortest(c, start, goal, 4, length_weight=LW), buffer=6.0, max_overlap=0.5)


def test_distinct_mode_finds_both_sides_of_an_obstacle():
    # A lethal block in the middle of a uniform map: the two competitive routes pass either side.
    c = np.full((60, 80), 0.2, dtype=np.float32)
    c[20:40, 30:50] = 1.0
    routes = distinct_alternatives(c, (30, 2), (30, 77), k=2, length_weight=LW, buffer=4)
    assert len(routes) == 2
    sides = sorted(np.sign(p.cells[:, 0][np.abs(p.cells[:, 1] - 40) < 5].mean() - 30) for p in routes)
    assert sides == [-1.0, 1.0]
    # Each is the optimum on its side. Below (rows >= 40, 10 rows down): octile (10, 28) twice
    # plus 19 along the block = 55 + 20 sqrt2; above (rows <= 19, 11 up): 53 + 22 sqrt2.
    unit = float(np.float32(0.2)) + LW
    assert routes[0].cost == pytest.approx(unit * (55 + 20 * np.sqrt(2)), abs=1e-9)
    assert routes[1].cost == pytest.approx(unit * (53 + 22 * np.sqrt(2)), abs=1e-9)


def test_distinct_mode_respects_stretch_bound():
    # One cheap corridor, the rest dear: no second route within 10 % of the optimum exists.
    c = np.full((40, 60), 0.9, dtype=np.float32)
    c[20, :] = 0.0
    routes = distinct_alternatives(c, (20, 0), (20, 59), k=4, length_weight=LW, max_stretch=0.1)
    assert len(routes) == 1


def test_plan_routes_modes():
    c = terrain(64, seed=3)
    c[2, 2] = c[60, 60] = 0.1
    exact = plan_routes(c, (2, 2), (60, 60), k=3, mode="exact", length_weight=LW)
    assert [p.cost for p in exact] == [p.cost for p in yen_k_shortest(c, (2, 2), (60, 60), 3, length_weight=LW)]
    distinct = plan_routes(c, (2, 2), (60, 60), k=3, buffer=3)
    assert distinct[0].cost == pytest.approx(exact[0].cost, abs=1e-9)
    with pytest.raises(InputError, match="unknown mode"):
        plan_routes(c, (2, 2), (60, 60), mode="fast")
    walled = c.copy()
    walled[:, 30] = 1.0
    assert plan_routes(walled, (2, 2), (60, 60)) == []


def test_distinct_trivial_cases():
    c = np.zeros((20, 20), dtype=np.float32)
    assert [p.cells.tolist() for p in distinct_alternatives(c, (3, 3), (3, 3))] == [[[3, 3]]]
    assert len(distinct_alternatives(c, (0, 0), (19, 19), k=1)) == 1
    c[5, 5] = 1.0
    assert distinct_alternatives(c, (5, 5), (0, 0)) == []


@pytest.mark.parametrize("radius", [16.0, 5.0, 2.5])
@pytest.mark.parametrize("jump, origin", [(1, (20, 25)), (3, (20, 25)), (1, (2, 47)), (2, (38, 1))])
def test_stamp_penalty_is_the_max_of_the_cones_around_the_route(radius, jump, origin):
    from lightning_trav.planning.alternatives import _stamp_penalty

    rng = np.random.default_rng(int(radius * 10) + jump)
    bump = rng.random((40, 50)) * 0.5
    # steps of up to ``jump`` cells (repeats included), near the edges for some origins
    route = np.clip(np.cumsum(rng.integers(-jump, jump + 1, size=(30, 2)), axis=0) + origin, [0, 0], [39, 49])
    want = bump.copy()
    rr, cc = np.mgrid[0:40, 0:50]
    for r0, c0 in route:
        d = np.sqrt((rr - r0) ** 2.0 + (cc - c0) ** 2.0)
        want = np.where(d < radius, np.maximum(want, 1.0 - d / radius), want)
    _stamp_penalty(bump, route[:, 0].astype(np.int64), route[:, 1].astype(np.int64), radius)
    assert np.array_equal(bump, want)
