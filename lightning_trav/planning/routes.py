"""One entry point for K candidate routes: the mode the benchmark and the robot share."""

from __future__ import annotations

import numpy as np

from lightning_trav import InputError
from lightning_trav.planning.alternatives import distinct_alternatives
from lightning_trav.planning.path import GridPath
from lightning_trav.planning.plan_cache import PlanCache
from lightning_trav.planning.settings import MODES, PlannerSettings
from lightning_trav.planning.yen import yen_k_shortest


def plan_routes(
    cost: np.ndarray,
    start: tuple[int, int],
    goal: tuple[int, int],
    k: int = 4,
    mode: str = "distinct",
    *,
    cache: PlanCache | None = None,
    **kw,
) -> list[GridPath]:
    """Up to ``k`` routes, cheapest first: ``distinct`` alternatives (default) or ``exact`` Yen.

    ``kw`` goes to the chosen planner (``length_weight``, ``lethal``; for ``distinct`` also
    ``buffer``, ``max_overlap``, ``max_stretch``, ``penalty``...). Empty list: unreachable.
    ``cache``: a :class:`PlanCache` a replanning session keeps (``distinct`` mode uses it; the
    routes are the same with or without it).
    """
    if mode == "distinct":
        return distinct_alternatives(cost, start, goal, k, cache=cache, **kw)
    if mode == "exact":
        return yen_k_shortest(cost, start, goal, k, **kw)
    raise InputError(f"plan_routes: unknown mode {mode!r}; expected one of {', '.join(MODES)}")


def plan_with(
    cost: np.ndarray, start: tuple[int, int], goal: tuple[int, int], settings: PlannerSettings,
    cache: PlanCache | None = None,
) -> list[GridPath]:
    """:func:`plan_routes` with every option from one :class:`PlannerSettings`."""
    return plan_routes(cost, start, goal, settings.k, settings.mode, cache=cache, **settings.mode_kw())
