"""PlanCache: a replan on the cached goal field returns bit for bit the routes of a cold plan."""

from __future__ import annotations

import numpy as np
import pytest

from lightning_trav.planning import PlanCache, distinct_alternatives, plan_routes
from lightning_trav.planning.grid_search import run_search
from lightning_trav.planning.path import traversal_weights

from .test_alternatives import terrain

LW = 0.05
KW = {"length_weight": LW, "buffer": 6.0}


def same_routes(a, b) -> bool:
    """Equal count, cells and cost (floats compared exactly)."""
    return len(a) == len(b) and all(np.array_equal(x.cells, y.cells) and x.cost == y.cost for x, y in zip(a, b))


def blocks_map() -> np.ndarray:
    """Uniform cost with lethal blocks: many exactly tied routes, where the tie order shows."""
    c = np.full((90, 120), 0.2, dtype=np.float32)
    c[20:40, 30:50] = c[50:75, 60:85] = c[10:30, 90:100] = 1.0
    return c


@pytest.mark.parametrize("make", [lambda: terrain(seed=1), blocks_map], ids=["terrain", "ties"])
def test_cached_replans_equal_cold_plans(make):
    c = make()
    h, w = c.shape
    start, goal = (5, 5), (h - 6, w - 6)
    c[start] = c[goal] = 0.2
    cache = PlanCache()
    first = distinct_alternatives(c, start, goal, 4, cache=cache, **KW)
    assert len(first) >= 2 and same_routes(first, distinct_alternatives(c, start, goal, 4, **KW))
    # The robot drives along the best route: the bound shrinks, the cached field serves.
    for step in (3, 10, len(first[0]) // 2):
        pose = tuple(int(x) for x in first[0].cells[step])
        warm = distinct_alternatives(c, pose, goal, 4, cache=cache, **KW)
        assert same_routes(warm, distinct_alternatives(c, pose, goal, 4, **KW))
    assert cache.hits == 3 and cache.misses == 1
    # Back at the start: the first field still serves (hits never narrow it).
    assert same_routes(distinct_alternatives(c, start, goal, 4, cache=cache, **KW), first)
    assert cache.hits == 4 and cache.misses == 1
    # Planned first half-way, then from the start, farther from the goal: a larger bound, computed anew.
    halfway = PlanCache()
    distinct_alternatives(c, pose, goal, 4, cache=halfway, **KW)
    assert same_routes(distinct_alternatives(c, start, goal, 4, cache=halfway, **KW), first)
    assert halfway.misses == 2
    # An obstacle on the best route: costs changed, so the field must not be reused blindly.
    blocked = c.copy()
    mid = first[0].cells[len(first[0]) // 2]
    blocked[mid[0] - 3 : mid[0] + 4, mid[1] - 3 : mid[1] + 4] = 1.0
    after = distinct_alternatives(blocked, start, goal, 4, cache=cache, **KW)
    assert same_routes(after, distinct_alternatives(blocked, start, goal, 4, **KW))
    assert not same_routes(after, first)  # the obstacle did move the routes
    assert cache.repairs == 1 and cache.misses == 1  # repaired within the cached margin, not recomputed
    # Cleared again (costs went down) and a new goal: still the cold plan's routes.
    assert same_routes(distinct_alternatives(c, start, goal, 4, cache=cache, **KW), first)
    other = (h // 2, w - 3)
    assert same_routes(plan_routes(c, start, other, 3, cache=cache, **KW), plan_routes(c, start, other, 3, **KW))


def test_bounded_field_is_a_prefix_of_a_wider_one():
    # The property the cache rests on: the field bounded for a far start, read where it is <= the
    # bound of a nearer start, is bit for bit the field (and tree) bounded for that nearer start.
    c = blocks_map()
    w = traversal_weights(c)
    goal, far, near = 85 * 120 + 110, 2 * 120 + 3, 40 * 120 + 60
    wide, wide_tree, _ = run_search(w, c.shape, goal, -1, length_weight=LW, bound_node=far, bound_factor=1.5)
    cold, cold_tree, _ = run_search(w, c.shape, goal, -1, length_weight=LW, bound_node=near, bound_factor=1.5)
    hmax = wide[near] * 1.5
    assert np.isfinite(hmax) and hmax < wide[far] * 1.5
    masked = np.where(wide <= hmax, wide, np.inf)
    assert np.array_equal(masked, cold)
    finite = np.isfinite(cold)
    assert 0 < finite.sum() < np.isfinite(wide).sum()
    assert np.array_equal(wide_tree[finite], cold_tree[finite])


def test_cache_follows_a_new_grid_shape():
    cache = PlanCache()
    a = terrain(64, seed=2)
    a[2, 2] = a[60, 60] = 0.1
    distinct_alternatives(a, (2, 2), (60, 60), 3, cache=cache, **KW)
    b = terrain(80, seed=3)
    b[2, 2] = b[70, 70] = 0.1
    assert same_routes(distinct_alternatives(b, (2, 2), (70, 70), 3, cache=cache, **KW),
                       distinct_alternatives(b, (2, 2), (70, 70), 3, **KW))
    assert cache.shape == (80, 80)


def test_goal_field_hit_reads_the_cold_field():
    # A hit hands back the wider field with the bound a cold plan would stop at: read where
    # <= hmax it is exactly the cold field, and on changed weights nothing stale is returned.
    c = blocks_map()
    w = traversal_weights(c)
    goal, far, near = 85 * 120 + 110, 2 * 120 + 3, 40 * 120 + 60
    cache = PlanCache()
    cache.goal_field(w, c.shape, goal, far, LW, 1.5)
    field, tree, hmax = cache.goal_field(w, c.shape, goal, near, LW, 1.5)
    assert cache.hits == 1
    cold, cold_tree, _ = run_search(w, c.shape, goal, -1, length_weight=LW, bound_node=near, bound_factor=1.5)
    assert hmax == cold[near] * 1.5
    assert np.array_equal(np.where(field <= hmax, field, np.inf), cold)
    assert np.array_equal(tree[np.isfinite(cold)], cold_tree[np.isfinite(cold)])
    w2 = w.copy()
    w2[near + 3] = np.inf
    field2, _, hmax2 = cache.goal_field(w2, c.shape, goal, near, LW, 1.5)
    assert cache.repairs == 1 and cache.misses == 1  # a cost rose: repaired, not recomputed
    fresh, _, _ = run_search(w2, c.shape, goal, -1, length_weight=LW, bound_node=near, bound_factor=1.5)
    assert np.array_equal(np.where(field2 <= hmax2, field2, np.inf), fresh)
    w3 = w2.copy()
    w3[near + 5] = 0.0  # a cost fell: never repaired, computed anew
    field3, _, hmax3 = cache.goal_field(w3, c.shape, goal, near, LW, 1.5)
    assert cache.misses == 2
    fresh, _, _ = run_search(w3, c.shape, goal, -1, length_weight=LW, bound_node=near, bound_factor=1.5)
    assert np.array_equal(np.where(field3 <= hmax3, field3, np.inf), fresh)
    assert np.isfinite(field3).sum() > np.isfinite(fresh).sum()  # settled the margin further


@pytest.mark.parametrize(
    "make", [lambda: terrain(seed=4), blocks_map, lambda: np.full((70, 90), 0.2, np.float32)],
    ids=["terrain", "ties", "uniform"],
)
def test_repaired_field_equals_the_cold_field_after_obstacles(make):
    # Costs only rise (obstacles, dearer cells): the repaired field and tree equal a cold search's
    # on the new weights, bit for bit where finite, obstacle after obstacle.
    c = make()
    h, wd = c.shape
    goal, start = (h - 6) * wd + (wd - 6), 5 * wd + 5
    c.flat[goal] = c.flat[start] = 0.2
    cache = PlanCache()
    w = traversal_weights(c)
    cache.goal_field(w, c.shape, goal, start, LW, 1.5)
    rng = np.random.default_rng(0)
    checked = 0
    for i in range(4):
        before = (cache.repairs, cache.hits)
        w = w.copy()
        r, q = rng.integers(10, h - 10), rng.integers(10, wd - 10)
        w.reshape(c.shape)[r - 3 : r + 4, q - 3 : q + 4] = np.inf if i % 2 == 0 else 0.95
        w[start] = min(w[start], 0.2)
        field, tree, hmax = cache.goal_field(w, c.shape, goal, start, LW, 1.5)
        cold, cold_tree, _ = run_search(w, c.shape, goal, -1, length_weight=LW, bound_node=start, bound_factor=1.5)
        if (cache.repairs, cache.hits) == (before[0] + 1, before[1] + 1):  # repaired and used
            checked += 1
            assert hmax == cold[start] * 1.5
            assert np.array_equal(np.where(field <= hmax, field, np.inf), cold)
            ok = np.isfinite(cold)
            assert np.array_equal(tree[ok], cold_tree[ok])
    assert checked >= 2


def test_a_new_goal_refills_the_old_field_with_nothing_stale():
    # A miss writes the new goal's field into the old one's arrays (no new ~200 MB at 4096^2):
    # every cell, settled or not, is the cold search's, so nothing of the first goal survives.
    c = blocks_map()
    w = traversal_weights(c)
    start, near_goal, far_goal = 5 * 120 + 5, 30 * 120 + 20, 85 * 120 + 110
    cache = PlanCache()
    first, first_tree, _ = cache.goal_field(w, c.shape, far_goal, start, LW, 1.5)
    field, tree, hmax = cache.goal_field(w, c.shape, near_goal, start, LW, 1.5)
    assert field is first and tree is first_tree and cache.misses == 2
    cold, cold_tree, _ = run_search(w, c.shape, near_goal, -1, length_weight=LW, bound_node=start,
                                    bound_factor=1.5 * (1.0 + cache.margin))
    assert np.array_equal(field, cold)  # inf beyond the wider bound, as the cold search leaves it
    ok = np.isfinite(cold)
    assert np.array_equal(tree[ok], cold_tree[ok]) and np.all(tree[~ok] == -1)
    assert hmax == cold[start] * 1.5


def test_a_prepared_cache_plans_as_a_fresh_one():
    # prepare() pages the search arrays in at a session's start; the plans are a fresh cache's.
    c = terrain(seed=2)
    start, goal = (5, 5), (c.shape[0] - 6, c.shape[1] - 6)
    c[start] = c[goal] = 0.2
    prepared = PlanCache()
    prepared.prepare(c.shape)
    assert (prepared.hits, prepared.misses, prepared.repairs) == (0, 0, 0)
    assert not prepared.space.n_touched and not prepared.bump.any() and not prepared.corridor.any()
    first = distinct_alternatives(c, start, goal, 4, cache=prepared, **KW)
    assert prepared.misses == 1 and same_routes(first, distinct_alternatives(c, start, goal, 4, **KW))
    pose = tuple(int(x) for x in first[0].cells[5])
    assert same_routes(distinct_alternatives(c, pose, goal, 4, cache=prepared, **KW),
                       distinct_alternatives(c, pose, goal, 4, **KW))
    assert prepared.hits == 1
