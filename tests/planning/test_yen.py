"""Exact Yen K-shortest loopless routes against networkx.shortest_simple_paths."""

from __future__ import annotations

import itertools

import networkx as nx
import numpy as np
import pytest

from lightning_trav.planning import astar, path_cost, yen_k_shortest

from .oracle import grid_graph

LW = 0.05


def oracle(c, start, goal, k):
    g = grid_graph(c, LW)
    paths = list(itertools.islice(nx.shortest_simple_paths(g, start, goal, weight="weight"), k))
    return paths, [nx.path_weight(g, p, "weight") for p in paths]


@pytest.mark.parametrize("seed", range(6))
def test_yen_equals_networkx_on_random_grids(seed):
    rng = np.random.default_rng(seed)
    h, w = rng.integers(5, 10, 2)
    c = rng.random((h, w)).astype(np.float32)
    c[rng.random(c.shape) < 0.15] = 1.0
    start, goal = (0, 0), (int(h) - 1, int(w) - 1)
    c[start] = c[goal] = 0.3
    k = 8
    ref_paths, ref_costs = oracle(c, start, goal, k)
    ours = yen_k_shortest(c, start, goal, k, length_weight=LW)
    assert len(ours) == len(ref_paths)
    assert [p.cost for p in ours] == pytest.approx(ref_costs, abs=1e-9)
    for p, rp, rc in zip(ours, ref_paths, ref_costs):
        cells = [tuple(x) for x in p.cells]
        assert len(set(cells)) == len(cells), "route has a loop"
        assert p.cost == path_cost(c, p.cells, length_weight=LW)
        ties = sum(abs(x - rc) < 1e-9 for x in ref_costs)
        if ties == 1:  # equal-cost routes may come in either order
            assert cells == rp
    assert len({p.cells.tobytes() for p in ours}) == len(ours)
    assert ours[0].cost == pytest.approx(astar(c, start, goal, length_weight=LW).cost, abs=1e-12)


def test_yen_returns_all_routes_when_fewer_than_k():
    # 2 x 2 free block: K4 between corners, 5 simple routes (direct, via either other cell,
    # via both in either order).
    c = np.array([[0.1, 0.2], [0.3, 0.4]], dtype=np.float32)
    ours = yen_k_shortest(c, (0, 0), (1, 1), k=10, length_weight=LW)
    ref_paths, ref_costs = oracle(c, (0, 0), (1, 1), 10)
    assert len(ours) == 5 == len(ref_paths)
    assert [p.cost for p in ours] == pytest.approx(ref_costs, abs=1e-12)


def test_yen_unreachable_and_trivial():
    c = np.zeros((5, 5), dtype=np.float32)
    c[:, 2] = 1.0
    assert yen_k_shortest(c, (0, 0), (0, 4)) == []
    one = yen_k_shortest(c, (1, 1), (1, 1), k=3)
    assert len(one) == 1 and one[0].cost == 0.0


def test_yen_on_a_lethal_corridor_has_exactly_the_corridor_routes():
    # A 1-cell corridor through a lethal map: exactly one loopless route exists.
    c = np.ones((5, 7), dtype=np.float32)
    c[2, :] = 0.2
    ours = yen_k_shortest(c, (2, 0), (2, 6), k=4, length_weight=LW)
    assert len(ours) == 1
    assert ours[0].cost == pytest.approx(6 * (0.2 + LW), abs=1e-6)
