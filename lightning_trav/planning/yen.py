"""Exact K shortest loopless routes (Yen 1971) with A* as the spur search."""

from __future__ import annotations

import heapq

import numpy as np

from lightning_trav.planning.grid_search import (
    H_FIELD,
    SearchSpace,
    _trace,
    cells_of,
    check_cell,
    check_costmap,
    direction_of,
    run_search,
)
from lightning_trav.planning.path import GridPath, path_cost, traversal_weights
from lightning_trav.planning.settings import DEFAULTS


def _common_prefix(a: np.ndarray, b: np.ndarray) -> int:
    """Length of the longest common prefix of two node sequences."""
    m = min(len(a), len(b))
    diff = np.flatnonzero(a[:m] != b[:m])
    return int(diff[0]) if diff.size else m


def yen_k_shortest(
    cost: np.ndarray,
    start: tuple[int, int],
    goal: tuple[int, int],
    k: int = 4,
    *,
    length_weight: float = DEFAULTS.length_weight,
    lethal: float = DEFAULTS.lethal,
) -> list[GridPath]:
    """The ``k`` cheapest loopless routes in increasing cost (fewer if fewer exist), exact.

    Spur searches are A* guided by the exact cost-to-go of the unrestricted graph (one
    Dijkstra from the goal): removing root nodes and edges only raises costs, so that field is
    a consistent heuristic and each spur search stays exact while expanding little.
    """
    c = check_costmap(cost, length_weight)
    s = check_cell(c.shape, start, "start")
    t = check_cell(c.shape, goal, "goal")
    width = c.shape[1]
    w = traversal_weights(c, lethal)
    w0 = w.copy()
    si, ti = s[0] * width + s[1], t[0] * width + t[1]
    if not (w[si] < np.inf and w[ti] < np.inf) or k < 1:
        return []
    to_goal, tree, _ = run_search(w, c.shape, ti, -1, length_weight=length_weight)
    if not np.isfinite(to_goal[si]):
        return []
    # The first route follows the goal-rooted shortest-path tree from the start.
    first = _trace(tree, ti, si)[::-1].copy()
    routes = [first]
    costs = [path_cost(c, cells_of(first, width), length_weight=length_weight, lethal=lethal)]
    candidates: list[tuple[float, int, bytes]] = []
    seen = {first.tobytes()}
    store: dict[bytes, np.ndarray] = {}
    counter = 0
    space = SearchSpace(c.shape)
    while len(routes) < k:
        prev = routes[-1]
        prefix = [_common_prefix(prev, r) for r in routes]
        blocked: list[int] = []
        for i in range(len(prev) - 1):
            spur = int(prev[i])
            banned = 0
            for r, lcp in zip(routes, prefix):
                if lcp >= i + 1 and len(r) > i + 1:
                    nxt = int(r[i + 1])
                    banned |= 1 << direction_of(nxt // width - spur // width, nxt % width - spur % width)
            g, parent, _ = run_search(
                w, c.shape, spur, ti, length_weight=length_weight, hmode=H_FIELD, hfield=to_goal,
                source_banned=banned, space=space,
            )
            found = np.isfinite(g[ti])
            spur_route = _trace(parent, spur, ti) if found else None
            space.reset()
            if found:
                route = np.concatenate([prev[:i], spur_route])
                key = route.tobytes()
                if key not in seen:
                    seen.add(key)
                    store[key] = route
                    rc = path_cost(c, cells_of(route, width), length_weight=length_weight, lethal=lethal)
                    heapq.heappush(candidates, (rc, counter, key))
                    counter += 1
            # Root nodes are off limits to later spurs of this round (loopless routes).
            w[spur] = np.inf
            blocked.append(spur)
        w[blocked] = w0[blocked]
        if not candidates:
            break
        rc, _, key = heapq.heappop(candidates)
        routes.append(store.pop(key))
        costs.append(rc)
    return [GridPath(cells_of(r, width), float(cst)) for r, cst in zip(routes, costs)]
