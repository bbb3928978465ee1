"""The route type returned by every planner, and the planner's objective evaluated on a route."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lightning_trav.planning.settings import DEFAULTS

SQRT2 = math.sqrt(2.0)


@dataclass(eq=False)  # arrays inside: compare cells explicitly
class GridPath:
    """A grid route: ``cells`` int64 (N, 2) row/col from start to goal, ``cost`` in cell units."""

    cells: np.ndarray
    cost: float

    def __len__(self) -> int:
        return int(self.cells.shape[0])


def traversal_weights(cost: np.ndarray, lethal: float = DEFAULTS.lethal) -> np.ndarray:
    """Flat float64 cell weights for the search: the cost, with ``inf`` where impassable."""
    c = np.asarray(cost)
    w = c.astype(np.float64).ravel()  # always a copy: searches mutate it (Yen blocks root nodes)
    w[~(w < lethal)] = np.inf  # NaN compares False, so nodata is impassable too
    return w


def path_cost(
    cost: np.ndarray,
    cells: np.ndarray,
    *,
    length_weight: float = DEFAULTS.length_weight,
    lethal: float = DEFAULTS.lethal,
) -> float:
    """Planner objective of a route: sum over steps of ``(0.5*(c_u+c_v) + length_weight) * step``.

    Summed in path order from the start, the same order as the search and as networkx, so
    equal routes give bit-equal costs. A step onto an impassable cell gives ``inf``.
    """
    cells = np.asarray(cells, dtype=np.int64)
    if len(cells) < 2:
        return 0.0
    c = np.asarray(cost)[cells[:, 0], cells[:, 1]].astype(np.float64)  # gather first: no float64 copy of the map
    c = np.where(c < lethal, c, np.inf)
    d = np.abs(np.diff(cells, axis=0))
    if np.any(d.max(axis=1) != 1):
        raise ValueError("path_cost: consecutive cells are not 8-neighbours")
    step = np.where(d.sum(axis=1) == 2, SQRT2, 1.0)
    edges = (0.5 * (c[:-1] + c[1:]) + length_weight) * step
    return float(np.cumsum(edges)[-1])  # cumsum adds sequentially (np.sum is pairwise)
