"""Every planner setting and its default in one frozen dataclass (cf. nav2 smac ``SearchInfo``).

A*, Yen, the distinct mode, the benchmark and the robot all take their defaults from
:class:`PlannerSettings`; the planners' keyword defaults read them from ``DEFAULTS``, so each
is written once.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from lightning_trav import InputError
from lightning_trav.planning.costs import DEFAULT_LENGTH_WEIGHT, LETHAL

MODES = ("distinct", "exact")


@dataclass(frozen=True)
class PlannerSettings:
    """What the planner needs besides the costmap and the endpoints."""

    k: int = 4  # candidate routes per query
    mode: str = "distinct"  # "distinct" alternatives or "exact" Yen K-shortest
    length_weight: float = DEFAULT_LENGTH_WEIGHT  # edge cost per cell of length
    lethal: float = LETHAL  # cost at or above which a cell is impassable
    snap_radius_m: float = 5.0  # an endpoint on an impassable cell moves at most this far
    # the distinct mode (lightning_trav.planning.alternatives.distinct_alternatives)
    buffer: float = 8.0  # cells: two routes are distinct when apart by more than this ...
    max_overlap: float = 0.5  # ... over more than this share of their length
    max_stretch: float = 0.5  # an alternative costs at most (1 + this) x the optimum
    penalty: float = 0.1  # cost per cell stamped around a kept route before re-planning
    penalty_radius: float | None = None  # cells the penalty decays over (None: 2 x buffer)
    tries: int = 4  # penalty doublings before giving up on another route
    refine_radius: float | None = None  # corridor (cells) of the re-optimisation (None: buffer / 2)
    alt_cells: int = 2_000_000  # larger maps: alternatives searched on the map pooled to at most this many cells

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise InputError(f"planner mode {self.mode!r}: expected one of {', '.join(MODES)}")
        if not (isinstance(self.k, int) and self.k >= 1):
            raise InputError(f"planner k: need at least one route, got {self.k}")
        if not (math.isfinite(self.length_weight) and self.length_weight >= 0):
            raise InputError(f"planner length_weight: must be finite and >= 0, got {self.length_weight}")
        if not self.lethal > 0:
            raise InputError(f"planner lethal: must be > 0, got {self.lethal}")
        if not (isinstance(self.alt_cells, int) and self.alt_cells >= 1):
            raise InputError(f"planner alt_cells: need at least one cell, got {self.alt_cells}")
        if not (math.isfinite(self.snap_radius_m) and self.snap_radius_m >= 0):
            raise InputError(f"planner snap_radius_m: must be a number of metres >= 0, got {self.snap_radius_m}")

    def search_kw(self) -> dict:
        """Keywords of every search (``astar``, ``yen_k_shortest``, ``dijkstra_field``)."""
        return {"length_weight": self.length_weight, "lethal": self.lethal}

    def distinct_kw(self) -> dict:
        """Keywords of ``distinct_alternatives`` (the search's and the distinct criterion's)."""
        return {**self.search_kw(), "buffer": self.buffer, "max_overlap": self.max_overlap,
                "max_stretch": self.max_stretch, "penalty": self.penalty, "penalty_radius": self.penalty_radius,
                "tries": self.tries, "refine_radius": self.refine_radius,
                "alt_cells": self.alt_cells}

    def mode_kw(self) -> dict:
        """Keywords of ``plan_routes`` in this settings' mode."""
        return self.distinct_kw() if self.mode == "distinct" else self.search_kw()

    def to_dict(self) -> dict:
        """JSON-able settings (what results record)."""
        return asdict(self)


DEFAULTS = PlannerSettings()
