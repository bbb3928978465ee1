"""What replans towards one goal share: the goal's cost-to-go field and the search buffers.

The ROS 2 node and ``deploy.replan`` plan again on every pose update and obstacle. Towards the
same goal on the same costs, the bounded Dijkstra field from the goal (about half of a cold
plan's time) is the same; only the bound moves with the pose. A field computed for a bound
``B`` is, up to any bound ``b <= B``, exactly the field a cold plan computes for ``b`` (the
search's total heap order makes the shorter search a prefix of the longer one), so a replan
that reads it only where it is ``<= b`` returns bit for bit the cold plan's routes.
"""

from __future__ import annotations

import numpy as np

from lightning_trav.planning.grid_search import MAX_FINITE, SearchSpace, run_search


class PlanCache:
    """Cost-to-go field of the last goal (with its weights and bound) and reusable search arrays.

    One per planner session (the costmap's shape may change; everything is rebuilt then).
    Reuse is checked, never assumed: the field is used only for the same goal, length weight
    and bit-equal cell weights, when the new bound lies within the cached one.
    """

    def __init__(self) -> None:
        self.shape: tuple[int, int] | None = None
        self.space: SearchSpace | None = None
        self.bump: np.ndarray | None = None  # penalty around kept routes, all 0 between plans
        self.corridor: np.ndarray | None = None  # refinement corridor, all 0 between plans
        self._key: tuple | None = None
        self._w: np.ndarray | None = None
        self._field: np.ndarray | None = None
        self._tree: np.ndarray | None = None
        self._bound = -np.inf
        self.hits = 0
        self.misses = 0

    def buffers(self, shape: tuple[int, int]) -> None:
        """Make ``space``, ``bump`` and ``corridor`` fit ``shape`` (a new shape drops the field)."""
        if self.shape != shape:
            self.shape = shape
            self.space = SearchSpace(shape)
            self.bump = np.zeros(shape[0] * shape[1], dtype=np.float64)
            self.corridor = np.zeros(shape[0] * shape[1], dtype=np.float64)
            self._key = self._w = self._field = self._tree = None

    def goal_field(
        self, w: np.ndarray, shape: tuple[int, int], goal: int, start: int, length_weight: float, bound_factor: float
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """(cost-to-go, goal-rooted tree, hmax): the field a cold plan would compute, bounded at
        ``bound_factor`` x cost-to-go of ``start``; read it only where it is ``<= hmax``."""
        self.buffers(shape)
        key = (goal, float(length_weight))
        if self._key == key and np.array_equal(self._w, w):
            hmax = self._field[start] * bound_factor
            if np.isfinite(self._field[start]) and hmax <= self._bound:
                self.hits += 1
                return self._field, self._tree, min(hmax, MAX_FINITE)
        self.misses += 1
        field, tree, _ = run_search(w, shape, goal, -1, length_weight=length_weight, bound_node=start,
                                    bound_factor=bound_factor)
        hmax = field[start] * bound_factor  # the bound the search itself stopped at
        self._key, self._w, self._field, self._tree = key, w.copy(), field, tree
        self._bound = hmax if np.isfinite(field[start]) else -np.inf
        return field, tree, min(hmax, MAX_FINITE)
