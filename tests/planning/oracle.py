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


from lightning_trav.planning.frechet_distance import frechet_reference as frechet_dp  # noqa: F401
