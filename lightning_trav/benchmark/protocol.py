"""The benchmark protocol: plan K candidates per held-out trajectory, keep the closest to the drive.

For each driven trajectory the endpoints become start and goal (snapped to the nearest
traversable cell within a stated radius), the planner returns K candidate routes on a costmap,
and the candidate with the smallest discrete Frechet distance d_F to the driven path is kept.
Every method gets exactly K candidates: when the distinct planner finds fewer routes that meet
its criterion, the list is filled with the next-best routes not already in it
(:func:`fill_candidates`), so min-over-K never favours a method whose alternatives were not
pruned (``n_distinct`` says how many came from the distinct planner). Per trajectory and costmap the protocol reports

* ``d_frechet_m`` (d_F@K): d_F between the chosen route and the driven path, in metres;
* ``d_frechet_1_m`` (d_F@1): d_F of candidate 0, the cheapest route: the one the robot drives;
* ``r_cost``: mean cost along the chosen route / mean cost along the driven path (same costmap);
* ``r_dist``: chosen route length / driven length.

Both polylines are resampled at one grid cell before d_F, so vertex spacing (GPS fixes every
few metres vs one vertex per cell) does not inflate the discrete distance: the result is within
half a cell of the continuous Frechet distance. The driven length is the polyline length of the
GPS trace; a grid route is 8-connected, so even a perfect replica has r_dist up to ~1.08.
Failures (endpoint off the map, no traversable cell near it, goal unreachable) are recorded as
the row's ``status``, never raised.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from pyproj.exceptions import CRSError

from lightning_trav import InputError
from lightning_trav.geo.crs import linear_unit_to_metres
from lightning_trav.geo.grid import SceneGrid
from lightning_trav.geo.polyline import cumulative_length, resample_by_arclength, section
from lightning_trav.planning import (
    GridPath,
    PlannerSettings,
    astar,
    cells_to_world,
    distinct_alternatives,
    frechet,
    path_length,
    path_mean_cost,
    plan_with,
    snap_to_traversable,
    world_to_cells,
    yen_k_shortest,
)

STATUS_OK = "ok"
STATUS_UNREACHABLE = "unreachable"
STATUS_SNAP_FAILED = "snap_failed"
STATUS_DEGENERATE = "degenerate"  # start and goal snap to the same cell, or < 2 points


# The benchmark plans with the robot's settings object: one source for every planner default.
PlanSettings = PlannerSettings


@dataclass
class TrajectoryResult:
    """One row of the benchmark: one driven trajectory scored on one costmap."""

    scene: str
    trajectory_id: str
    method: str
    status: str
    d_frechet_m: float = math.nan
    r_cost: float = math.nan
    r_dist: float = math.nan
    chosen_index: int = -1
    n_candidates: int = 0
    n_distinct: int = 0  # candidates from the distinct planner; the rest filled by exact next-cheapest
    d_frechet_1_m: float = math.nan  # d_F of candidate 0, the cheapest (what the robot drives)
    planning_time_s: float = math.nan
    driven_length_m: float = math.nan
    planned_length_m: float = math.nan
    driven_mean_cost: float = math.nan
    planned_mean_cost: float = math.nan
    start_snap_m: float = math.nan
    goal_snap_m: float = math.nan
    error: str = ""
    candidates: list[np.ndarray] = field(default_factory=list, repr=False)  # (N, 2) row/col each
    candidate_d_frechet_m: list[float] = field(default_factory=list, repr=False)
    candidate_plan_cost: list[float] = field(default_factory=list, repr=False)  # planner objective

    @property
    def ok(self) -> bool:
        """True when the row holds metrics."""
        return self.status == STATUS_OK


# Column order of the per-row CSV (README documents each one).
ROW_COLUMNS = (
    "scene", "trajectory_id", "method", "status", "d_frechet_m", "d_frechet_1_m", "r_cost", "r_dist",
    "chosen_index", "n_candidates", "n_distinct", "planning_time_s", "driven_length_m", "planned_length_m",
    "driven_mean_cost", "planned_mean_cost", "start_snap_m", "goal_snap_m", "error",
)


def metres_per_unit(grid: SceneGrid) -> float:
    """Metres per CRS unit of the scene grid (1 for UTM; 0.3048 for feet)."""
    return _metres_per_unit(grid.crs)


@lru_cache(maxsize=32)
def _metres_per_unit(crs) -> float:
    # Cached: building a pyproj CRS costs a millisecond, more than a small plan.
    try:
        return linear_unit_to_metres(crs)
    except (CRSError, ValueError, IndexError):  # geographic or odd CRS: prepared scenes are projected
        return 1.0


def split_legs(trajectory: dict, leg_m: float) -> list[dict]:
    """Consecutive legs of about ``leg_m`` driven metres (world units), each a trajectory of its own.

    Long traces that chain several trips, loop back or idle would otherwise be scored as one
    start -> goal query whose optimum has little to do with the drive. Cut points are
    interpolated on the polyline; a last piece shorter than half a leg joins the previous one.
    Ids become ``<id>/leg<NN>``. ``leg_m <= 0`` returns the trajectory unchanged.
    """
    xy = np.asarray(trajectory["xy"], dtype=np.float64)
    if leg_m <= 0 or len(xy) < 2:
        return [trajectory]
    s = cumulative_length(xy)
    n = max(1, round(s[-1] / leg_m))
    if n == 1:
        return [trajectory]
    cuts = np.linspace(0.0, s[-1], n + 1)
    out = []
    for i in range(n):
        a, b = cuts[i], cuts[i + 1]
        pts = section(xy, s, a, b)
        out.append({**trajectory, "id": f"{trajectory.get('id', '')}/leg{i:02d}", "xy": pts,
                    "parent_id": trajectory.get("id", ""), "start": pts[0].tolist(), "goal": pts[-1].tolist(),
                    "length_m": float(b - a)})
    return out


def route_frechet_m(
    grid: SceneGrid, route_cells: np.ndarray, driven_xy: np.ndarray, mpu: float | None = None
) -> float:
    """d_F in metres between a grid route and a driven world polyline, both resampled at one cell.

    ``mpu`` (metres per CRS unit) may be passed by callers that already know it.
    """
    step = grid.res
    a = resample_by_arclength(cells_to_world(grid, route_cells), step)
    b = resample_by_arclength(driven_xy, step)
    return float(frechet(a, b)) * (metres_per_unit(grid) if mpu is None else mpu)


def driven_length_m(grid: SceneGrid, xy: np.ndarray, mpu: float | None = None) -> float:
    """Length of a driven world polyline in metres."""
    return path_length(world_to_cells(grid, xy), grid.res) * (metres_per_unit(grid) if mpu is None else mpu)


def driven_mean_cost(cost: np.ndarray, grid: SceneGrid, xy: np.ndarray) -> float:
    """Length-weighted mean cost along a driven world polyline (the planner's metric)."""
    return float(path_mean_cost(cost, world_to_cells(grid, xy)))


def ratio(a: float, b: float) -> float:
    """A / b, NaN when undefined (b == 0 or either is NaN)."""
    if not (math.isfinite(a) and math.isfinite(b)) or b == 0:
        return math.nan
    return a / b


def endpoint_cell(
    cost: np.ndarray, grid: SceneGrid, xy: np.ndarray, radius_cells: float, lethal: float, what: str,
    mpu: float = 1.0,
) -> tuple[tuple[int, int], float]:
    """Traversable grid cell for a world endpoint and how far (metres) it was moved.

    A point off the map is first brought to the nearest border cell; the move counts against
    the snap radius, so only endpoints within ``radius`` of the map are accepted.
    """
    r, c = grid.world_to_cell(xy[0], xy[1])
    r, c = int(r), int(c)
    rc = min(max(r, 0), grid.height - 1)
    cc = min(max(c, 0), grid.width - 1)
    off = math.hypot(rc - r, cc - c)
    if off > radius_cells:
        raise InputError(
            f"{what} ({xy[0]:.2f}, {xy[1]:.2f}) lies {off * grid.res:.1f} m outside the map "
            f"(snap radius {radius_cells * grid.res:g} m)"
        )
    sr, sc = snap_to_traversable(cost, (rc, cc), radius_cells - off, lethal, name=what)
    moved = math.hypot(sr - r, sc - c) * grid.res * mpu
    return (sr, sc), moved


# The fill (see fill_candidates): the distinct planner's penalised re-planning with its criteria
# lifted: a 2-cell buffer, any overlap, any route up to twice the optimum's cost, no
# re-optimisation (which would pull each detour back onto the optimum), never on a pooled map
# (detours a few cells apart are finer than its blocks).
FILL_PLANNER = {"buffer": 2.0, "max_overlap": 1.0, "max_stretch": 1.0, "refine_radius": 0.0, "alt_cells": sys.maxsize}


def fill_candidates(
    cost: np.ndarray, start: tuple[int, int], goal: tuple[int, int], routes: list[GridPath], settings: PlanSettings
) -> list[GridPath]:
    """``routes`` followed by the next-best routes not already among them, up to K.

    The next-best routes are those the distinct planner's re-planning finds with its criteria
    lifted (``FILL_PLANNER``: near-optimal detours a few cells from the routes found so far,
    typically within a few % of the optimum's cost), cheapest first; Yen's exact next-cheapest
    routes cover any still missing (about 4x slower). The filled routes follow the distinct
    ones, cheapest first. Fewer than K only where fewer loopless routes exist.
    """
    if len(routes) >= settings.k or not routes or settings.mode == "exact":  # exact: Yen found all there are
        return list(routes)
    have = {np.asarray(p.cells, np.int64).tobytes() for p in routes}
    out = list(routes)

    def take(paths: list[GridPath]) -> None:
        for p in sorted(paths, key=lambda p: p.cost):
            key = np.asarray(p.cells, np.int64).tobytes()
            if len(out) < settings.k and key not in have:
                have.add(key)
                out.append(p)

    kw = settings.search_kw()
    fill = {**settings.distinct_kw(), **FILL_PLANNER}
    take(distinct_alternatives(cost, start, goal, settings.k + 1, **fill))
    if len(out) < settings.k:
        take(yen_k_shortest(cost, start, goal, settings.k + len(out), **kw))
    return out[: len(routes)] + sorted(out[len(routes) :], key=lambda p: p.cost)


def route_metrics(
    cost: np.ndarray, grid: SceneGrid, route_cells: np.ndarray, driven_xy: np.ndarray,
    d_frechet_m: float | None = None,
) -> dict[str, float]:
    """d_F (m), r_c, r_d and their parts for one route against one driven polyline."""
    mpu = metres_per_unit(grid)
    driven_len = driven_length_m(grid, driven_xy, mpu)
    planned_len = path_length(route_cells, grid.res) * mpu
    driven_mc = driven_mean_cost(cost, grid, driven_xy)
    planned_mc = float(path_mean_cost(cost, route_cells))
    return {
        "d_frechet_m": route_frechet_m(grid, route_cells, driven_xy, mpu) if d_frechet_m is None else d_frechet_m,
        "r_cost": ratio(planned_mc, driven_mc),
        "r_dist": ratio(planned_len, driven_len),
        "driven_length_m": driven_len,
        "planned_length_m": planned_len,
        "driven_mean_cost": driven_mc,
        "planned_mean_cost": planned_mc,
    }


def evaluate_trajectory(
    cost: np.ndarray,
    grid: SceneGrid,
    trajectory: dict,
    settings: PlanSettings,
    *,
    scene: str = "",
    method: str = "",
    metrics: bool = True,
) -> TrajectoryResult:
    """Plan exactly K candidates between a trajectory's endpoints, keep the one closest to the drive.

    Candidates come cheapest first, filled by :func:`fill_candidates`; d_F@1 is candidate 0's.

    ``metrics=False`` stops after d_F (the weight sweep needs nothing else).
    """
    xy = np.asarray(trajectory["xy"], dtype=np.float64)
    res = TrajectoryResult(scene=scene, trajectory_id=str(trajectory.get("id", "")), method=method, status="")
    mpu = metres_per_unit(grid)
    if metrics:
        res.driven_length_m = driven_length_m(grid, xy, mpu)
    if len(xy) < 2:
        res.status, res.error = STATUS_DEGENERATE, "trajectory has fewer than 2 points"
        return res
    radius = settings.snap_radius_m / (grid.res * mpu)
    try:
        start, res.start_snap_m = endpoint_cell(cost, grid, xy[0], radius, settings.lethal, "start", mpu)
        goal, res.goal_snap_m = endpoint_cell(cost, grid, xy[-1], radius, settings.lethal, "goal", mpu)
    except InputError as exc:
        res.status, res.error = STATUS_SNAP_FAILED, str(exc)
        return res
    if start == goal:
        res.status, res.error = STATUS_DEGENERATE, "start and goal fall on the same cell"
        return res
    t0 = time.perf_counter()
    if settings.k == 1:  # the optimum alone (the weight sweep): A* is exact and ~3x cheaper than Yen
        best = astar(cost, start, goal, **settings.search_kw())
        routes = [] if best is None else [best]
    else:
        routes = plan_with(cost, start, goal, settings)
    if not routes:
        res.planning_time_s = time.perf_counter() - t0
        res.status, res.error = STATUS_UNREACHABLE, f"no route from {start} to {goal} (row, col)"
        return res
    res.n_distinct = len(routes)
    routes = fill_candidates(cost, start, goal, routes, settings)
    res.planning_time_s = time.perf_counter() - t0
    res.candidates = [np.asarray(p.cells, dtype=np.int64) for p in routes]
    res.candidate_plan_cost = [float(p.cost) for p in routes]
    res.n_candidates = len(routes)
    res.candidate_d_frechet_m = [route_frechet_m(grid, c, xy, mpu) for c in res.candidates]
    res.chosen_index = int(np.argmin(res.candidate_d_frechet_m))  # first on ties: the cheapest
    best = res.candidate_d_frechet_m[res.chosen_index]
    res.d_frechet_1_m = res.candidate_d_frechet_m[0]
    res.status = STATUS_OK
    if not metrics:
        res.d_frechet_m = best
        return res
    for k, v in route_metrics(cost, grid, res.candidates[res.chosen_index], xy, best).items():
        setattr(res, k, v)
    return res
