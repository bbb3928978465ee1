"""Route planning on costmaps (no torch): A*, exact Yen K-shortest, distinct alternatives, Frechet.

Cost grid: float (H, W) in [0, 1]; cells with cost >= ``lethal`` or NaN are impassable. Edge
u->v (8-connected): ``(0.5 * (c_u + c_v) + length_weight) * step``, step 1 or sqrt(2) cells.
Constants in :mod:`~lightning_trav.planning.costs`, every setting and default in
:class:`~lightning_trav.planning.settings.PlannerSettings`.
"""

from lightning_trav.planning.alternatives import (
    are_distinct,
    distinct_alternatives,
    max_pairwise_overlap,
    overlap_share,
)
from lightning_trav.planning.costs import DEFAULT_LENGTH_WEIGHT, FREE, LETHAL
from lightning_trav.planning.errors import EndpointOccupied, NoPathFound, PlanningError
from lightning_trav.planning.frechet_distance import frechet
from lightning_trav.planning.grid_search import astar, dijkstra_field
from lightning_trav.planning.metrics import (
    cells_to_world,
    path_length,
    path_mean_cost,
    world_to_cells,
)
from lightning_trav.planning.path import GridPath, path_cost
from lightning_trav.planning.plan_cache import PlanCache
from lightning_trav.planning.routes import plan_routes, plan_with
from lightning_trav.planning.settings import DEFAULTS, MODES, PlannerSettings
from lightning_trav.planning.snap import snap_to_traversable
from lightning_trav.planning.yen import yen_k_shortest

__all__ = [
    "DEFAULTS",
    "EndpointOccupied",
    "DEFAULT_LENGTH_WEIGHT",
    "FREE",
    "LETHAL",
    "MODES",
    "GridPath",
    "NoPathFound",
    "PlanCache",
    "PlannerSettings",
    "PlanningError",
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
    "plan_with",
    "snap_to_traversable",
    "world_to_cells",
    "yen_k_shortest",
]
