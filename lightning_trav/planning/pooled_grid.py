"""The costmap pooled into blocks, where the distinct mode searches for alternatives on large maps.

A penalised search must settle every cell whose detour costs less than the penalty it pays
(26-28 % of a 4096^2 map per alternative, corner to corner: docs/planning_speed.md), and no
consistent heuristic cheap enough to compute bounds that penalty. The alternatives are a
heuristic of their own (the optimum of a penalised cost, re-optimised on true costs inside a
corridor), so on a map larger than ``alt_cells`` they are searched on a grid of ``p x p``
blocks and only their corridor is searched at full resolution. The best route is never
pooled: it comes from the exact field of the full-resolution map.

A block costs the mean cost of its passable cells and is impassable when more than half of
its cells are: a thin gap in a wall is then closed to the coarse search (its alternatives go
round), a scatter of lethal cells in open ground is not. The blocks of the start and the goal
are always passable (they hold a passable cell).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


def pool_factor(shape: tuple[int, int], max_cells: int) -> int:
    """Smallest block side ``p`` whose pooled grid has at most ``max_cells`` cells (1: no pooling)."""
    h, w = int(shape[0]), int(shape[1])
    if max_cells <= 0:
        raise ValueError(f"pool_factor: max_cells must be > 0, got {max_cells}")
    p = max(1, math.isqrt((h * w) // max_cells))
    while math.ceil(h / p) * math.ceil(w / p) > max_cells:
        p += 1
    return p


@njit(cache=True, nogil=True)
def _block_sums(c, p, lethal, total, n_open, n_cells):
    """Per block: the sum of its passable cells' costs, their count and its cell count (one pass)."""
    h, w = c.shape
    for r in range(h):
        br = r // p
        for q in range(w):
            bq = q // p
            x = c[r, q]
            n_cells[br, bq] += 1
            if x < lethal:  # NaN compares False: unknown is impassable, as in traversal_weights
                total[br, bq] += x
                n_open[br, bq] += 1


def pooled_costs(cost: np.ndarray, p: int, lethal: float, keep: tuple[tuple[int, int], ...]) -> np.ndarray:
    """(ceil(H/p), ceil(W/p)) float64 block costs; ``lethal`` where a block is impassable.

    ``keep``: full-resolution cells whose blocks stay passable (the start and the goal).
    """
    c = np.asarray(cost)
    hb, wb = math.ceil(c.shape[0] / p), math.ceil(c.shape[1] / p)
    total = np.zeros((hb, wb))
    n_open = np.zeros((hb, wb), dtype=np.int64)
    n_cells = np.zeros((hb, wb), dtype=np.int64)
    _block_sums(c, int(p), float(lethal), total, n_open, n_cells)
    out = np.full((hb, wb), float(lethal))
    ok = n_open * 2 >= n_cells  # edge blocks are partial: their own cell count
    for r, q in keep:
        ok[r // p, q // p] = n_open[r // p, q // p] > 0
    out[ok] = total[ok] / n_open[ok]
    return out


def block_centres(blocks: np.ndarray, p: int, shape: tuple[int, int]) -> np.ndarray:
    """Full-resolution cells at the blocks' centres (clipped into partial edge blocks)."""
    centre = np.asarray(blocks, dtype=np.int64) * p + p // 2
    return np.minimum(centre, np.array([shape[0] - 1, shape[1] - 1], dtype=np.int64))
