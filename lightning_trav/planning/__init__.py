"""Route planning on costmaps (no torch): A*, exact Yen K-shortest, distinct alternatives, Frechet.

Cost grid: float (H, W) in [0, 1]; cells with cost >= ``lethal`` or NaN are impassable. Edge
u->v (8-connected): ``(0.5 * (c_u + c_v) + length_weight) * step``, step 1 or sqrt(2) cells.
"""

from lightning_trav.planning.alternatives import (
    are_distinct,
    distinct_alternatives,
    max_pairwise_overlap,
    overlap_share,
)
from lightning_trav.planning.frechet_distance import frechet
from lightning_trav.planning.grid_search import astar, dijkstra_field, snap_to_traversable
from lightning_trav.planning.metrics import (
    cells_to_world,
    path_length,
    path_mean_cost,
    world_to_cells,
)
from lightning_trav.planning.path import Path, path_cost
from lightning_trav.planning.plan_cache import PlanCache
from lightning_trav.planning.routes import MODES, plan_routes
from lightning_trav.planning.yen import yen_k_shortest

__all__ = [
    "MODES",
    "Path",
    "PlanCache",
    "are_distinct",
    "astar",
    "cells_to_world",
    "dijkstra_field",
    "distinct_alternatives",
    "frechet",
    "max_pairwise_overlap",
    "overlap_share",
    "path_cost",
    "path_length",
    "path_mean_cost",
    "plan_routes",
    "snap_to_traversable",
    "world_to_cells",
    "yen_k_shortest",
]
