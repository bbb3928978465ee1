"""Independent reference implementations the planning tests compare against."""

from __future__ import annotations

import math

import networkx as nx
import numpy as np


def grid_graph(cost: np.ndarray, length_weight: float = 0.05, lethal: float = 1.0) -> nx.Graph:
    """Networkx graph of the costmap with the planner's edge weights, written out independently."""
    g = nx.Graph()
    h, w = cost.shape
    for r in range(h):
        for c in range(w):
            if not cost[r, c] < lethal:
                continue
            g.add_node((r, c))
            for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
                r2, c2 = r + dr, c + dc
                if 0 <= r2 < h and 0 <= c2 < w and cost[r2, c2] < lethal:
                    step = math.sqrt(2.0) if dr and dc else 1.0
                    weight = (0.5 * (float(cost[r, c]) + float(cost[r2, c2])) + length_weight) * step
                    g.add_edge((r, c), (r2, c2), weight=weight)
    return g


def frechet_dp(p: np.ndarray, q: np.ndarray) -> float:
    """Discrete Frechet distance by the memoised recursion of Eiter and Mannila (1994).

    Written here from the definition (not the module under test): c(i, j) = max(d(p_i, q_j),
    min(c(i-1, j), c(i-1, j-1), c(i, j-1))), c(0, 0) = d(p_0, q_0), out-of-table entries +inf.
    """
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    d = np.sqrt(((p[:, None, :] - q[None, :, :]) ** 2).sum(axis=2))  # all pair distances
    n, m = d.shape
    c = np.full((n + 1, m + 1), np.inf)  # c[i + 1, j + 1] holds c(i, j); row/col 0 are the +inf border
    for i in range(n):
        for j in range(m):
            prev = 0.0 if i == j == 0 else min(c[i, j + 1], c[i, j], c[i + 1, j])
            c[i + 1, j + 1] = max(d[i, j], prev)
    return float(c[n, m])
