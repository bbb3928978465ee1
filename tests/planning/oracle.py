"""Independent reference implementations the planning tests compare against."""

from __future__ import annotations

import math

import networkx as nx
import numpy as np


def grid_graph(cost: np.ndarray, length_weight: float = 0.05, lethal: float = 1.0) -> nx.Graph:
    """networkx graph of the costmap with the planner's edge weights, written out independently."""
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
    """Plain full-table discrete Frechet DP (Eiter and Mannila 1994), recursion written out."""
    n, m = len(p), len(q)
    ca = [[0.0] * m for _ in range(n)]
    for i in range(n):
        for j in range(m):
            d = math.sqrt(sum((float(a) - float(b)) ** 2 for a, b in zip(p[i], q[j])))
            if i == 0 and j == 0:
                ca[i][j] = d
            elif i == 0:
                ca[i][j] = max(ca[i][j - 1], d)
            elif j == 0:
                ca[i][j] = max(ca[i - 1][j], d)
            else:
                ca[i][j] = max(min(ca[i - 1][j], ca[i - 1][j - 1], ca[i][j - 1]), d)
    return ca[n - 1][m - 1]
