"""Constructed human drives: the optimal routes on a known cost, so a tuner can be checked to recover it."""

from __future__ import annotations

import numpy as np

from lightning_trav.geo.grid import SceneGrid
from lightning_trav.planning import astar, cells_to_world


def optimal_drives(cost: np.ndarray, grid: SceneGrid, n_traj: int, rng: np.random.Generator,
                   length_weight: float) -> list[dict]:
    """``n_traj`` trajectories (id, world xy): A* routes between random endpoints at least 0.6 x size apart."""
    size = cost.shape[0]
    trajs = []
    while len(trajs) < n_traj:
        a, b = rng.integers(2, size - 2, size=(2, 2))
        if np.hypot(*(a - b)) < size * 0.6:
            continue
        p = astar(cost, tuple(a), tuple(b), length_weight=length_weight)
        trajs.append({"id": f"t{len(trajs)}", "xy": cells_to_world(grid, p.cells)})
    return trajs
