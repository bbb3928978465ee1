"""A* and the Dijkstra field: exact optimal costs on hand-made costmaps (nav2 style)."""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest

from lightning_trav import InputError
from lightning_trav.planning import GridPath, astar, dijkstra_field, path_cost, snap_to_traversable

from .oracle import grid_graph

LW = 0.05
S2 = math.sqrt(2.0)


def assert_valid_route(cost: np.ndarray, p: GridPath, start, goal, lethal: float = 1.0) -> None:
    """Starts and ends right, 8-connected steps, no impassable cell, cost = the objective."""
    assert p.cells.dtype == np.int64 and p.cells.shape[1] == 2
    assert tuple(p.cells[0]) == tuple(start) and tuple(p.cells[-1]) == tuple(goal)
    steps = np.abs(np.diff(p.cells, axis=0))
    assert np.all(steps.max(axis=1) == 1)
    vals = cost[p.cells[:, 0], p.cells[:, 1]]
    assert np.all(vals < lethal), "route crosses a lethal or nodata cell"
    assert p.cost == path_cost(cost, p.cells, length_weight=LW, lethal=lethal)


def island_map() -> np.ndarray:
    """11 x 21 uniform cost 0.25 with a lethal 5 x 5 island at rows 3-7, cols 8-12."""
    c = np.full((11, 21), 0.25, dtype=np.float32)
    c[3:8, 8:13] = 1.0
    return c


def test_lethal_island_exact_cost():
    c = island_map()
    p = astar(c, (5, 0), (5, 20), length_weight=LW)
    assert p is not None
    assert_valid_route(c, p, (5, 0), (5, 20))
    # Uniform cost: every step costs (0.25 + LW) x its length. The route must clear row 2 (or
    # 8) over cols 8-12: octile (3 rows, 8 cols) = 5 + 3 sqrt2 each side of a 4-cell straight.
    assert p.cost == pytest.approx((0.25 + LW) * (14 + 6 * S2), abs=1e-12)
    assert not np.any((p.cells[:, 0] >= 3) & (p.cells[:, 0] <= 7) & (p.cells[:, 1] >= 8) & (p.cells[:, 1] <= 12))


def test_cheap_corridor_beats_straight_line():
    # Cost 0.9 everywhere but a free corridor (cost 0) along row 0. Straight along row 5 costs
    # 20 x 0.95 = 19. Via the corridor: 4 vertical steps at 0.95, one at (0.45 + LW) = 0.5 into
    # it, 20 steps at LW, and the same down: 2 x 4.3 + 1.0 = 9.6. Diagonals in the 0.9 region
    # cost 0.95 sqrt2 to save only a corridor step worth LW, so vertical is optimal.
    c = np.full((11, 21), 0.9, dtype=np.float32)
    c[0, :] = 0.0
    p = astar(c, (5, 0), (5, 20), length_weight=LW)
    assert_valid_route(c, p, (5, 0), (5, 20))
    expected = 2 * (4 * (np.float64(np.float32(0.9)) + LW) + (0.5 * np.float64(np.float32(0.9)) + LW)) + 20 * LW
    assert p.cost == pytest.approx(expected, abs=1e-12)
    assert np.all(c[p.cells[:, 0], p.cells[:, 1]][5:-5] == 0.0)


def test_edge_of_grid_neighbours():
    # A wall across the map with its only gap in the last column: the route must use the
    # right border cells, and corners must not wrap around (flat index +-1 across rows).
    c = np.full((6, 6), 0.0, dtype=np.float32)
    c[3, :5] = 1.0
    p = astar(c, (5, 0), (0, 0), length_weight=LW)
    assert_valid_route(c, p, (5, 0), (0, 0))
    assert (3, 5) in {tuple(x) for x in p.cells}
    # (5,0) -> (4,4): octile 4 cols/1 row = 3 + sqrt2; -> (3,5) diagonal; -> (2,4) diagonal;
    # -> (0,0): octile 4 cols/2 rows = 2 + 2 sqrt2. All cells cost 0, so each step costs LW x len.
    assert p.cost == pytest.approx(LW * (5 + 5 * S2), abs=1e-12)
    corner = astar(c, (0, 5), (0, 0), length_weight=LW)
    assert corner.cost == pytest.approx(5 * LW, abs=1e-12) and len(corner) == 6


def test_start_equals_goal():
    c = island_map()
    p = astar(c, (2, 2), (2, 2))
    assert p.cells.tolist() == [[2, 2]] and p.cost == 0.0


def test_unreachable_and_lethal_endpoints_return_none():
    c = np.zeros((9, 9), dtype=np.float32)
    c[3:6, 3:6] = 1.0
    c[4, 4] = 0.1  # a free cell walled in
    assert astar(c, (0, 0), (4, 4)) is None
    assert astar(c, (0, 0), (3, 3)) is None  # goal lethal
    c2 = c.copy()
    c2[3:6, 3:6] = np.nan  # nodata is impassable too
    c2[4, 4] = 0.0
    assert astar(c2, (0, 0), (4, 4)) is None
    assert astar(c, (0, 0), (8, 8)) is not None


def test_lethal_threshold_option():
    # A 0.3 wall over rows 0-7 of col 4, gap at row 8. Crossing it straight costs
    # 6 x 0.15 + 2 x 0.25 = 1.4; the detour through (8, 4): octile 2 x (4 + 4 sqrt2) at 0.15 = 2.90.
    c = np.full((9, 9), 0.1, dtype=np.float32)
    c[:8, 4] = 0.3
    free = astar(c, (0, 0), (0, 8))
    assert free.cost == pytest.approx(6 * (0.1 + LW) + 2 * (0.5 * (0.1 + 0.3) + LW), abs=1e-6)
    low = astar(c, (0, 0), (0, 8), lethal=0.3)
    assert np.all(c[low.cells[:, 0], low.cells[:, 1]] < 0.3)
    assert (8, 4) in {tuple(x) for x in low.cells}
    assert low.cost == pytest.approx(2 * (4 + 4 * S2) * (np.float64(np.float32(0.1)) + LW), abs=1e-12)


def test_off_grid_raises_input_error():
    c = island_map()
    with pytest.raises(InputError, match="outside the 11x21 grid"):
        astar(c, (-1, 0), (5, 5))
    with pytest.raises(InputError, match="goal"):
        astar(c, (0, 0), (5, 21))
    with pytest.raises(InputError, match="negative cost"):
        astar(c - 1.0, (0, 0), (1, 1))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_astar_and_field_match_networkx(seed):
    rng = np.random.default_rng(seed)
    c = rng.random((17, 23)).astype(np.float32)
    c[rng.random(c.shape) < 0.2] = 1.0
    c[0, 0] = c[16, 22] = 0.5
    g = grid_graph(c, LW)
    ref = nx.single_source_dijkstra_path_length(g, (0, 0), weight="weight")
    field = dijkstra_field(c, (0, 0), length_weight=LW)
    for (r, q), d in ref.items():
        assert field[r, q] == pytest.approx(d, abs=1e-9)
    assert np.isinf(field).sum() == c.size - len(ref)
    for goal in [(16, 22), (8, 11), (0, 22)]:
        p = astar(c, (0, 0), goal, length_weight=LW)
        if goal not in ref:
            assert p is None
            continue
        assert_valid_route(c, p, (0, 0), goal)
        assert p.cost == pytest.approx(ref[goal], abs=1e-9)


def test_snap_to_traversable():
    c = np.zeros((10, 10), dtype=np.float32)
    c[2:7, 2:7] = 1.0
    assert snap_to_traversable(c, (0, 0), 3) == (0, 0)
    assert snap_to_traversable(c, (4, 3), 3) == (4, 1)
    assert snap_to_traversable(c, (3, 3), 2) == (1, 3)  # tie with (3, 1): smallest (row, col)
    with pytest.raises(InputError, match=r"no traversable cell within 1\.9 cells of \(3, 3\)"):
        snap_to_traversable(c, (3, 3), 1.9)
    with pytest.raises(InputError, match=r"scene\.tif: cell \(10, 0\) is outside"):
        snap_to_traversable(c, (10, 0), 5, name="scene.tif")


def test_path_cost_rejects_jumps():
    with pytest.raises(ValueError):
        path_cost(np.zeros((4, 4)), np.array([[0, 0], [2, 2]]))


def test_bounded_field_is_exact_where_finite():
    from lightning_trav.planning.grid_search import run_search
    from lightning_trav.planning.path import traversal_weights

    rng = np.random.default_rng(5)
    c = rng.random((40, 50)).astype(np.float32)
    w = traversal_weights(c)
    full, _, _ = run_search(w, c.shape, 0, -1, length_weight=LW)
    target = 20 * 50 + 10
    bounded, _, expanded = run_search(w, c.shape, 0, -1, length_weight=LW, bound_node=target, bound_factor=1.3)
    limit = full[target] * 1.3
    assert expanded < c.size
    assert np.array_equal(bounded[full <= limit], full[full <= limit])
    assert np.all(np.isinf(bounded[full > limit]))
