"""The bucketed goal field: bit for bit the heap search's field and tree, on maps with lethal islands and ties."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter

from lightning_trav.planning import bucket_field
from lightning_trav.planning.bucket_field import goal_field
from lightning_trav.planning.grid_search import run_search
from lightning_trav.planning.path import traversal_weights


def island_map(seed: int, quantised: bool) -> np.ndarray:
    """Smooth random costs with lethal islands; ``quantised``: 5 cost levels, so many exactly tied routes."""
    rng = np.random.default_rng(seed)
    n, m = (int(x) for x in rng.integers(24, 90, size=2))
    c = gaussian_filter(rng.random((n, m)), 2.0)
    c = (c - c.min()) / (c.max() - c.min())
    c[gaussian_filter(rng.random((n, m)), 3.0) > 0.55] = 1.0
    return np.round(c * 4) / 4 if quantised else c


def endpoints(w: np.ndarray, seed: int) -> tuple[int, int]:
    rng = np.random.default_rng(seed + 1000)
    free = np.flatnonzero(np.isfinite(w))
    return int(free[rng.integers(free.size)]), int(free[rng.integers(free.size)])


def heap_field(w, shape, goal, start, factor, lw):
    g, parent, _ = run_search(w, shape, goal, -1, length_weight=lw, bound_node=start, bound_factor=factor)
    return g, parent


@pytest.mark.parametrize("seed", range(30))
def test_bucket_field_equals_heap_field(seed, monkeypatch):
    quantised = seed % 2 == 0
    c = island_map(seed, quantised)
    w = traversal_weights(c, 1.0)
    goal, start = endpoints(w, seed)
    lw = (0.05, 1e-3, 0.5)[seed % 3]
    factor = (1.5, 1.65, np.inf)[seed % 3]
    ref_g, ref_parent = heap_field(w, c.shape, goal, start, factor, lw)
    # The bucketed search must run here, not the heap fallback.
    monkeypatch.setattr(bucket_field, "run_search", lambda *a, **k: pytest.fail("fell back to the heap search"))
    g, tree = goal_field(w, c.shape, goal, start, factor, lw)
    settled = np.isfinite(ref_g)
    assert np.array_equal(g, ref_g)  # bit for bit, inf where the bound stopped the heap search
    assert np.array_equal(tree[settled], ref_parent[settled])
    assert np.all(tree[~settled] == -1)


def test_zero_cost_edges_fall_back_to_the_heap_search():
    c = island_map(3, quantised=True)  # has cells of cost 0: with length weight 0 an edge can cost 0
    w = traversal_weights(c, 1.0)
    goal, start = endpoints(w, 3)
    ref_g, ref_parent = heap_field(w, c.shape, goal, start, 1.5, 0.0)
    g, tree = goal_field(w, c.shape, goal, start, 1.5, 0.0)
    settled = np.isfinite(ref_g)
    assert np.array_equal(g, ref_g) and np.array_equal(tree[settled], ref_parent[settled])


def test_lethal_goal_gives_an_empty_field():
    c = island_map(5, quantised=False)
    w = traversal_weights(c, 1.0)
    goal = int(np.flatnonzero(~np.isfinite(w))[0])
    g, _ = goal_field(w, c.shape, goal, endpoints(w, 5)[0], 1.5, 0.05)
    assert not np.isfinite(g).any()
