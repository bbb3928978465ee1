"""What replans towards one goal share: the goal's cost-to-go field and the search buffers.

The ROS 2 node and ``deploy.replan`` plan again on every pose update and obstacle. Towards the
same goal on the same costs, the bounded Dijkstra field from the goal (about half of a cold
plan's time) is the same; only the bound moves with the pose. A field computed for a bound
``B`` is, up to any bound ``b <= B``, exactly the field a cold plan computes for ``b`` (the
search's total heap order makes the shorter search a prefix of the longer one), so a replan
that reads it only where it is ``<= b`` returns bit for bit the cold plan's routes.

Obstacles only raise costs. Then only the cells whose shortest path to the goal crossed a dearer
cell (the changed cells' subtrees in the goal-rooted tree) can change: those are cleared and
settled again from their unchanged neighbours (a Dijkstra seeded there, capped at the cached
bound), and their tree parents are set by the rule the cold search follows, the first settled
neighbour that gives the cell its cost, i.e. the least (cost, cell id): the repaired field and
tree are bit for bit the cold ones. That rule needs every edge to cost more than rounding can
absorb, so the repair runs only with ``length_weight > 0`` (else the field is computed anew).
"""

from __future__ import annotations

import math
import threading

import numpy as np
from numba import njit

from lightning_trav.planning.bucket_field import canonical_parents, goal_field, repair_field
from lightning_trav.planning.grid_search import _DC, _DR, _STEP, MAX_FINITE, SearchSpace


@njit(cache=True, nogil=True)
def _subtrees(field, tree, changed, height, width, mark, out):
    """Cells (finite in ``field``) whose tree path to the root passes a ``changed`` cell, marked in ``mark``.

    ``mark`` comes in all 0 and ``out`` has a slot per cell; returns ``out``'s filled part (the
    caller clears their marks after use).
    """
    n = 0
    for v in changed:
        if field[v] < np.inf and mark[v] == 0:
            mark[v] = 1
            out[n] = v
            n += 1
    i = 0
    while i < n:
        u = out[i]
        i += 1
        ur = u // width
        uc = u - ur * width
        for d in range(8):
            vr = ur + _DR[d]
            vc = uc + _DC[d]
            if 0 <= vr < height and 0 <= vc < width:
                v = vr * width + vc
                if mark[v] == 0 and tree[v] == u and field[v] < np.inf:
                    mark[v] = 1
                    out[n] = v
                    n += 1
    return out[:n]


@njit(cache=True, nogil=True)
def _seed(field, w, cells, mark, height, width, length_weight):
    """Clear ``cells``; give each its best cost over unmarked neighbours (as the search sums it); the seeded ones."""
    for v in cells:
        field[v] = np.inf
    seeds = np.empty(cells.shape[0], dtype=np.int64)
    n = 0
    for v in cells:
        wv = w[v]
        if not (wv < np.inf):
            continue
        vr = v // width
        vc = v - vr * width
        best = np.inf
        for d in range(8):
            ur = vr + _DR[d]
            uc = vc + _DC[d]
            if 0 <= ur < height and 0 <= uc < width:
                u = ur * width + uc
                if mark[u] == 0 and field[u] < np.inf and w[u] < np.inf:
                    best = min(best, field[u] + (0.5 * (w[u] + wv) + length_weight) * _STEP[d])
        if best < np.inf:
            field[v] = best
            seeds[n] = v
            n += 1
    return seeds[:n]


class PlanCache:
    """Cost-to-go field of the last goal (with its weights and bound) and reusable search arrays.

    One per planner session (the costmap's shape may change; everything is rebuilt then).
    ``misses`` counts fields computed, ``hits`` fields reused, ``repairs`` fields repaired.
    Reuse is checked, never assumed: the field is used only for the same goal, length weight
    and bit-equal cell weights, when the new bound lies within the cached one.
    """

    def __init__(self, margin: float = 0.1) -> None:
        # The field is settled (1 + margin) x further than a cold plan needs, so that an obstacle
        # that lengthens the route by up to that much is repaired, not recomputed.
        self.margin = float(margin)
        self.shape: tuple[int, int] | None = None  # the search buffers' grid
        self._field_shape: tuple[int, int] | None = None  # the field's
        self.space: SearchSpace | None = None
        self.bump: np.ndarray | None = None  # penalty around kept routes, all 0 between plans
        self.corridor: np.ndarray | None = None  # refinement corridor, all 0 between plans
        self.sharp: np.ndarray | None = None  # the penalised searches' sharpened heuristic, scratch
        self._mark: np.ndarray | None = None  # a repair's subtree mask (all 0 between repairs) and cell list
        self._cells: np.ndarray | None = None
        self._key: tuple | None = None
        self._w: np.ndarray | None = None
        self._field: np.ndarray | None = None
        self._tree: np.ndarray | None = None
        self._bound = -np.inf
        self._pooled: PlanCache | None = None
        self._lock = threading.Lock()
        self.hits = 0
        self.misses = 0
        self.repairs = 0

    def buffers(self, shape: tuple[int, int]) -> bool:
        """Make ``space``, ``bump``, ``corridor`` and ``sharp`` fit ``shape``; True when they were made anew.

        The field has a shape of its own (:meth:`goal_field` drops it on a new one), so that a
        second thread can make these while the field is computed (the distinct mode's pooled
        search does on a large map: ~1 GB of arrays at 4096^2); a lock keeps a repair in the
        other thread from reading them half made.
        """
        with self._lock:
            if self.shape == shape:
                return False
            self.space = SearchSpace(shape)
            self.bump = np.zeros(shape[0] * shape[1], dtype=np.float64)
            self.corridor = np.zeros(shape[0] * shape[1], dtype=np.float64)
            self.sharp = np.empty(shape[0] * shape[1], dtype=np.float64)
            self._mark = self._cells = None  # made by the first repair
            self.shape = shape
            return True

    def _fit_field(self, shape: tuple[int, int]) -> None:
        """Drop the field when the grid's shape changed."""
        if self._field_shape != shape:
            self._field_shape = shape
            self._key = self._w = self._field = self._tree = None

    def prepare(self, shape: tuple[int, int]) -> None:
        """Make the buffers for ``shape`` and write every page of them now (a session's start).

        numpy maps large arrays lazily: the first plan on a 4096^2 map otherwise pays the page
        faults of ~1 GB of search arrays (about a second here). The values are what
        :meth:`buffers` makes them (the scratch arrays' contents are never read before written).
        """
        self.buffers(shape)
        sp = self.space
        for a in (sp.hkey, sp.hg, sp.hnode, sp.touched, self.sharp):
            a.fill(0)
        self.page_in()
        self._fit_field(shape)
        if self._field is None:  # the arrays the first field is written into (no field yet: _key stays None)
            n = shape[0] * shape[1]  # (no weights array: the distinct mode hands its own over, keep=True)
            self._field = np.full(n, np.inf)
            self._tree = np.full(n, -1, dtype=np.int32)

    def page_in(self) -> None:
        """Write the zeros of ``bump`` and ``corridor`` now (np.zeros maps them on first write: a plan's stamps)."""
        for a in (self.bump, self.corridor):
            a.fill(0.0)

    def pooled(self) -> PlanCache:
        """The cache of the pooled grid the distinct mode searches alternatives on (a large map's)."""
        if self._pooled is None:
            self._pooled = PlanCache(self.margin)
        return self._pooled

    def goal_field(
        self, w: np.ndarray, shape: tuple[int, int], goal: int, start: int, length_weight: float, bound_factor: float,
        keep: bool = False,
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """(cost-to-go, goal-rooted tree, hmax): the field a cold plan would compute.

        Bounded at ``bound_factor`` x cost-to-go of ``start``; read it only where it is ``<= hmax``.
        ``keep``: the cache may hold ``w`` itself instead of a copy (the caller never changes it
        afterwards; a copy of a 4096^2 map costs 0.05-0.3 s).
        """
        self._fit_field(shape)
        key = (goal, float(length_weight))
        if self._key == key and not np.array_equal(self._w, w):
            self._repair(w, shape, goal, length_weight, keep)  # leaves _w equal to w, or drops the field
        if self._key == key:
            hmax = self._field[start] * bound_factor
            if np.isfinite(self._field[start]) and hmax <= self._bound:
                self.hits += 1
                return self._field, self._tree, min(hmax, MAX_FINITE)
        self.misses += 1
        wider = bound_factor * (1.0 + self.margin)
        # The old field's arrays (same shape: _fit_field() drops them on a new one) are refilled, not reallocated.
        old = (self._field, self._tree) if self._field is not None else None
        field, tree = goal_field(w, shape, goal, start, wider, length_weight, out=old)
        self._key, self._field, self._tree = key, field, tree
        self._keep_weights(w, keep)
        self._bound = field[start] * wider if np.isfinite(field[start]) else -np.inf  # where the search stopped
        return field, tree, min(field[start] * bound_factor, MAX_FINITE)

    def _repair(self, w: np.ndarray, shape: tuple[int, int], goal: int, length_weight: float, keep: bool) -> None:
        """Bring the cached field to weights ``w`` when they only rose (else drop it)."""
        # Rounding must not absorb an edge (cost >= length_weight) anywhere below the bound.
        exact = length_weight > 0 and math.isfinite(self._bound) and length_weight > self._bound * 2.0**-40
        if not (exact and np.all(w >= self._w)):
            self._key = None
            return
        changed = np.flatnonzero(w != self._w)
        if w[goal] != self._w[goal]:
            self._key = None
            return
        h, wd = shape
        self.buffers(shape)  # the repair's search space (made already: this field was computed on this shape)
        if self._mark is None:
            self._mark = np.zeros(h * wd, dtype=np.uint8)
            self._cells = np.empty(h * wd, dtype=np.int64)
        cells = _subtrees(self._field, self._tree, changed, h, wd, self._mark, self._cells)
        seeds = _seed(self._field, w, cells, self._mark, h, wd, float(length_weight))
        self._mark[cells] = 0
        repair_field(w, shape, self._field, seeds, self._bound, float(length_weight), self.space)
        canonical_parents(self._field, w, self._tree, cells, h, wd, float(length_weight))
        self._keep_weights(w, keep)
        self.repairs += 1

    def _keep_weights(self, w: np.ndarray, keep: bool) -> None:
        """The weights the field is of: ``w`` itself when ``keep``, else a copy (into the old array when it fits)."""
        if keep:
            self._w = w
        elif self._w is not None and self._w.shape == w.shape and self._w is not w:
            np.copyto(self._w, w)
        else:
            self._w = w.copy()
