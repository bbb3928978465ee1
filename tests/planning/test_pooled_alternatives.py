"""Alternatives searched on the pooled map (large maps): exact optimum, the criterion, bit-identical replans."""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest

from lightning_trav.planning import PlanCache, are_distinct, distinct_alternatives, path_cost
from lightning_trav.planning.pooled_grid import block_centres, pool_factor, pooled_costs

from .oracle import grid_graph
from .test_alternatives import terrain
from .test_plan_cache import same_routes

LW = 0.05
KW = {"length_weight": LW, "buffer": 6.0}


@pytest.mark.parametrize(
    ("shape", "max_cells", "p"),
    [((1024, 1024), 2_000_000, 1), ((2048, 2048), 2_000_000, 2), ((4096, 4096), 2_000_000, 3),
     ((160, 160), 6400, 2), ((160, 160), 6399, 3), ((7, 3), 1, 7), ((100, 10), 10, 10)],
)
def test_pool_factor_is_the_smallest_block_that_fits(shape, max_cells, p):
    assert pool_factor(shape, max_cells) == p
    rows, cols = -(-shape[0] // p), -(-shape[1] // p)
    assert rows * cols <= max_cells
    if p > 1:
        q = p - 1
        assert -(-shape[0] // q) * -(-shape[1] // q) > max_cells


def test_pooled_costs_by_hand():
    c = np.array([
        [0.2, 0.4, 1.0, 1.0, 0.1],
        [0.6, 0.8, 1.0, 0.5, 0.3],
        [np.nan, 1.0, 0.0, 0.0, 1.0],
    ], dtype=np.float32)
    out = pooled_costs(c, 2, 1.0, keep=())

    def f(*x):  # a block's mean, summed in float64 over the float32 cells
        return sum(float(np.float32(v)) for v in x) / len(x)

    # Block (0, 0): four passable cells; (0, 1): one of four, impassable; (0, 2): a partial block
    # (2 cells, both passable); (1, 0): NaN and lethal, none passable; (1, 1): two of two
    # passable; (1, 2): one cell, lethal.
    expected = [[f(0.2, 0.4, 0.6, 0.8), 1.0, f(0.1, 0.3)], [1.0, 0.0, 1.0]]
    np.testing.assert_allclose(out, expected, rtol=0, atol=1e-12)
    # Half the cells passable is enough; a kept cell's block is passable whenever it holds one.
    assert pooled_costs(c, 2, 1.0, keep=((1, 3),))[0, 1] == pytest.approx(0.5)
    assert pooled_costs(c, 2, 1.0, keep=((2, 0),))[1, 0] == 1.0  # nothing passable to keep


def test_block_centres_stay_on_the_grid():
    blocks = np.array([[0, 0], [1, 2], [2, 2]])
    np.testing.assert_array_equal(block_centres(blocks, 3, (8, 7)), [[1, 1], [4, 6], [7, 6]])


def lethal_islands(n: int, seed: int) -> np.ndarray:
    """terrain() with extra small lethal islands scattered over it."""
    rng = np.random.default_rng(100 + seed)
    c = terrain(n, seed)
    for r, q in rng.integers(4, n - 4, size=(40, 2)):
        c[r - 1 : r + 2, q - 1 : q + 2] = 1.0
    return c


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
@pytest.mark.parametrize("alt_cells", [1600, 700])  # 160^2 pooled 4 x 4 and 7 x 7
def test_pooled_alternatives_keep_the_exact_optimum_and_the_criterion(seed, alt_cells):
    c = lethal_islands(160, seed)
    start, goal = (5, 5), (150, 152)
    c[start] = c[goal] = 0.2
    routes = distinct_alternatives(c, start, goal, 4, alt_cells=alt_cells, **KW)
    graph = grid_graph(c, LW)
    exact = nx.dijkstra_path_length(graph, start, goal)
    assert routes[0].cost == pytest.approx(exact, rel=1e-12)
    assert len(routes) >= 2  # the pooled search found alternatives
    assert are_distinct(routes, buffer=6.0, max_overlap=0.5)
    costs = [r.cost for r in routes]
    assert costs == sorted(costs) and costs[-1] <= 1.5 * exact * (1 + 1e-12)
    for r in routes:
        assert tuple(r.cells[0]) == start and tuple(r.cells[-1]) == goal
        assert np.all(np.abs(np.diff(r.cells, axis=0)).max(axis=1) == 1)  # 8-connected
        assert np.all(c[r.cells[:, 0], r.cells[:, 1]] < 1.0)
        assert r.cost == path_cost(c, r.cells, length_weight=LW)
    # Unpooled, the same optimum (bit for bit: the same field traced).
    full = distinct_alternatives(c, start, goal, 4, **KW)
    assert np.array_equal(full[0].cells, routes[0].cells) and full[0].cost == routes[0].cost


def test_pooled_replans_equal_cold_plans():
    c = lethal_islands(160, 5)
    start, goal = (5, 5), (150, 152)
    c[start] = c[goal] = 0.2
    kw = {**KW, "alt_cells": 1600}
    cache = PlanCache()
    first = distinct_alternatives(c, start, goal, 4, cache=cache, **kw)
    assert len(first) >= 2 and same_routes(first, distinct_alternatives(c, start, goal, 4, **kw))
    for step in (4, len(first[0]) // 3):
        pose = tuple(int(x) for x in first[0].cells[step])
        assert same_routes(distinct_alternatives(c, pose, goal, 4, cache=cache, **kw),
                           distinct_alternatives(c, pose, goal, 4, **kw))
    pooled = cache.pooled()
    assert (cache.misses, cache.hits) == (1, 2) and pooled.misses == 1 and pooled.hits >= 1
    blocked = c.copy()
    mid = first[0].cells[len(first[0]) // 2]
    blocked[mid[0] - 3 : mid[0] + 4, mid[1] - 3 : mid[1] + 4] = 1.0
    after = distinct_alternatives(blocked, start, goal, 4, cache=cache, **kw)
    assert same_routes(after, distinct_alternatives(blocked, start, goal, 4, **kw))
    assert not same_routes(after, first) and cache.repairs == 1


def test_pooled_plan_with_the_goal_out_of_reach():
    c = terrain(120, 4)
    c[:, 60] = 1.0  # a wall: nothing crosses
    c[5, 5] = c[110, 110] = 0.2
    assert distinct_alternatives(c, (5, 5), (110, 110), 4, alt_cells=900, **KW) == []
