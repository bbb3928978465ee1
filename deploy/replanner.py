"""Planning on a fixed costmap with injectable obstacles: the :class:`Replanner` (no torch).

The robot-side planner object ``deploy.onboard``, the JSON-lines loop (``deploy.replan``) and
the ROS 2 node share: K routes from the current pose to the goal, with start/goal snapping,
obstacles burnt into the costmap and the goal's cost-to-go kept across replans.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np
from lightning_trav_deploy.obstacles import disk_cells
from lightning_trav_deploy.waypoints import Waypoints, route_waypoints, utm_crs_of
from rasterio.crs import CRS

from lightning_trav import InputError
from lightning_trav.geo.crs import linear_unit_to_metres, transformer
from lightning_trav.geo.grid import SceneGrid
from lightning_trav.planning import DEFAULTS, NoPathFound, PlanCache, PlannerSettings, plan_with, snap_to_traversable
from lightning_trav.planning.metrics import path_length
from lightning_trav.planning.pooled_grid import pool_factor

DEFAULT_SPACING_M = 10.0  # waypoint spacing along a route


def check_projected(grid: SceneGrid, source: str) -> None:
    """InputError for a costmap in a geographic CRS: cells in degrees make metres meaningless."""
    if grid.crs is None:
        raise InputError(f"{source}: costmap has no CRS")
    if grid.crs.is_geographic:
        raise InputError(f"{source}: costmap CRS {grid.crs.to_string()} is geographic (degrees); planning "
                         f"needs a projected CRS in metres (reproject it, e.g. to UTM)")


@dataclass
class Route:
    """One planned alternative: grid cells, objective, metrics, and its waypoints."""

    rank: int
    cells: np.ndarray
    cost: float  # planner objective in cell units
    length_m: float
    mean_cost: float  # length-weighted mean of C along the route
    cost_per_m: float  # planner objective per metre driven
    waypoints: Waypoints

    def summary(self) -> dict:
        """JSON-ready properties (no geometry)."""
        return {"rank": self.rank, "length_m": round(self.length_m, 3), "mean_cost": round(self.mean_cost, 5),
                "cost_per_m": round(self.cost_per_m, 5), "n_waypoints": len(self.waypoints)}


def positions_to_cells(grid: SceneGrid, utm_crs: CRS, x: np.ndarray, y: np.ndarray, *,
                       lonlat: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(rows, cols, inside) of UTM (x=easting, y=northing in ``utm_crs``) or WGS84 (x=lon, y=lat) positions.

    One transform for all of them; ``inside`` is False off the grid and at non-finite coordinates.
    """
    x, y = np.broadcast_arrays(np.asarray(x, np.float64), np.asarray(y, np.float64))
    rows, cols = np.full(x.shape, -1, np.int64), np.full(x.shape, -1, np.int64)
    finite = np.isfinite(x) & np.isfinite(y)
    gx, gy = transformer(4326 if lonlat else utm_crs, grid.crs).transform(x[finite], y[finite])
    with np.errstate(invalid="ignore"):  # a point the transform cannot map (inf) is off the grid
        ok = np.isfinite(gx) & np.isfinite(gy)
        r, c = grid.world_to_cell(np.where(ok, gx, np.nan), np.where(ok, gy, np.nan))
    rows[finite], cols[finite] = np.where(ok, r, -1), np.where(ok, c, -1)
    return rows, cols, finite & grid.contains_cell(rows, cols)


def position_to_cell(grid: SceneGrid, utm_crs: CRS, x: float, y: float, *, lonlat: bool = False,
                     what: str = "point") -> tuple[int, int]:
    """Cell of a UTM (x=easting, y=northing in ``utm_crs``) or WGS84 (x=lon, y=lat) position; InputError off it."""
    if not (math.isfinite(x) and math.isfinite(y)):
        raise InputError(f"{what}: non-finite coordinates ({x}, {y})")
    rows, cols, inside = positions_to_cells(grid, utm_crs, np.array([x]), np.array([y]), lonlat=lonlat)
    if not inside[0]:
        unit = "lon/lat" if lonlat else f"UTM EPSG:{utm_crs.to_epsg()}"
        left, bottom, right, top = grid.bounds
        raise InputError(
            f"{what}: ({x:.6f}, {y:.6f}) {unit} is outside the costmap "
            f"(bounds {left:.1f}, {bottom:.1f}, {right:.1f}, {top:.1f} in the map CRS)"
        )
    return int(rows[0]), int(cols[0])


@dataclass(frozen=True)
class Burn:
    """What one burn-in did: points burnt, points skipped (off the map or a bad radius), cells changed.

    ``rows``/``cols``: the cells the disks covered (changed or not), what a map patch rewrites.
    """

    burnt: int
    skipped: int
    changed: int
    rows: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64), compare=False, repr=False)
    cols: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64), compare=False, repr=False)


class Replanner:
    """K distinct routes from the current pose to the goal on a costmap with injectable obstacles."""

    def __init__(
        self,
        costmap: np.ndarray,
        grid: SceneGrid,
        settings: PlannerSettings = DEFAULTS,
        *,
        spacing_m: float = DEFAULT_SPACING_M,
        utm_crs: CRS | None = None,
        **overrides,
    ) -> None:
        """``overrides``: :class:`PlannerSettings` fields (``k=``, ``mode=``, ...) to apply over ``settings``."""
        # float64, as the benchmark plans: 1 - T for T ~ 1e-8 must stay below lethal (in float32 it is 1.0)
        cost = np.asarray(costmap, dtype=np.float64)
        if cost.shape != grid.shape:
            raise InputError(f"costmap: shape {cost.shape} does not match its grid {grid.shape}")
        check_projected(grid, "costmap")
        check_plan_args(
            overrides.get("k", settings.k), spacing_m, overrides.get("snap_radius_m", settings.snap_radius_m)
        )
        try:
            self.settings = replace(settings, **overrides)
        except TypeError as exc:
            raise InputError(f"planner settings: {exc}") from None
        self.base = cost.copy()
        self.cost = cost.copy()  # base with the obstacles burnt in; what the planner sees
        self.grid = grid
        self.spacing_m = spacing_m
        self.metres_per_unit = linear_unit_to_metres(grid.crs)
        self.res_m = grid.res * self.metres_per_unit
        self.snap_cells = self.settings.snap_radius_m / self.res_m
        self.utm_crs = utm_crs or utm_crs_of(grid)
        self.pose: tuple[int, int] | None = None
        self.goal: tuple[int, int] | None = None
        self.obstacles: list[dict] = []  # one record per burn-in: points, cells hit, cost
        self.snapped: dict[str, tuple[int, int] | None] = {"pose": None, "goal": None}  # cells of the last plan
        self.cache = PlanCache()  # the goal's cost-to-go field across replans (same routes, faster)

    @property
    def k(self) -> int:
        """Routes per plan."""
        return self.settings.k

    @property
    def lethal(self) -> float:
        """Cost at or above which a cell is impassable."""
        return self.settings.lethal

    @property
    def length_weight(self) -> float:
        """Edge cost per cell of length."""
        return self.settings.length_weight

    # -- positions -------------------------------------------------------------------------
    def to_cell(self, x: float, y: float, *, lonlat: bool = False, what: str = "point") -> tuple[int, int]:
        """Grid cell of a UTM (x=easting, y=northing) or WGS84 (x=lon, y=lat) position; InputError off the map."""
        return position_to_cell(self.grid, self.utm_crs, x, y, lonlat=lonlat, what=what)

    def _snap(self, cell: tuple[int, int], what: str) -> tuple[int, int]:
        return snap_to_traversable(self.cost, cell, self.snap_cells, self.lethal, name=f"{what} on lethal terrain")

    def set_pose(self, x: float, y: float, *, lonlat: bool = False) -> tuple[int, int]:
        """Set the robot position (snapped within ``snap_radius_m`` when on lethal terrain)."""
        self.pose = self.to_cell(x, y, lonlat=lonlat, what="pose")
        return self.pose

    def set_goal(self, x: float, y: float, *, lonlat: bool = False) -> tuple[int, int]:
        """Set the goal position."""
        self.goal = self.to_cell(x, y, lonlat=lonlat, what="goal")
        return self.goal

    def set_pose_cell(self, cell: tuple[int, int]) -> None:
        """Set the robot position as a grid cell."""
        self.pose = (int(cell[0]), int(cell[1]))

    def set_goal_cell(self, cell: tuple[int, int]) -> None:
        """Set the goal as a grid cell."""
        self.goal = (int(cell[0]), int(cell[1]))

    # -- obstacles -------------------------------------------------------------------------
    def add_obstacle(
        self, x: float, y: float, radius: float, *, lonlat: bool = False, cost: float | None = None
    ) -> int:
        """Burn a disk of ``radius`` metres (cost ``cost``, default lethal) into the costmap; cells changed.

        InputError for a bad radius or a position off the map (:meth:`add_obstacles` skips those).
        """
        if not (radius > 0 and math.isfinite(radius)):
            raise InputError(f"obstacle: radius must be a positive number of metres, got {radius}")
        self.to_cell(x, y, lonlat=lonlat, what="obstacle")  # off the map: the error names the bounds
        return self.add_obstacles(np.array([x]), np.array([y]), radius, lonlat=lonlat, cost=cost).changed

    def add_obstacles(
        self, x: np.ndarray, y: np.ndarray, radius: np.ndarray | float, *, lonlat: bool = False,
        cost: float | None = None,
    ) -> Burn:
        """Burn disks of ``radius`` metres (one or one per point) at UTM or WGS84 positions into the costmap.

        Vectorised: one transform for all points, one disk per grid cell (the widest on it), one
        write. A point off the map, non-finite or with a radius that is not a positive number is
        skipped, not fatal; the cells are those :meth:`add_obstacle` would burn point by point.

        Args:
            x: easting (or longitude with ``lonlat``) of each point.
            y: northing (or latitude) of each point.
            radius: disk radius in metres, a scalar or one per point.
            lonlat: positions are WGS84 longitude/latitude.
            cost: cost burnt in (cells keep a higher cost); default lethal.

        Returns:
            The :class:`Burn` counts. InputError for a negative cost.
        """
        value = self.lethal if cost is None else float(cost)
        if not 0 <= value:
            raise InputError(f"obstacle: cost must be >= 0, got {value}")
        x, y, radius = np.broadcast_arrays(
            np.asarray(x, np.float64).ravel(), np.asarray(y, np.float64).ravel(),
            np.asarray(radius, np.float64).ravel(),
        )
        rows, cols, ok = positions_to_cells(self.grid, self.utm_crs, x, y, lonlat=lonlat)
        with np.errstate(invalid="ignore"):
            ok &= np.isfinite(radius) & (radius > 0)
        hit = disk_cells(self.grid.shape, rows[ok], cols[ok], radius[ok] / self.res_m)
        before = self.cost[hit]
        after = np.maximum(np.nan_to_num(before, nan=value), value)  # an obstacle never lowers a cost
        self.cost[hit] = after
        burn = Burn(burnt=int(ok.sum()), skipped=int((~ok).sum()), changed=int((after != before).sum()),
                    rows=hit[0], cols=hit[1])
        if burn.burnt:
            # One record per burn-in, not per point: a million-point cloud must not cost a million dicts.
            self.obstacles.append({"points": burn.burnt, "cells": int(hit[0].size), "cost": value})
        return burn

    def clear_obstacles(self) -> None:
        """Back to the network's costmap."""
        self.cost = self.base.copy()
        self.obstacles.clear()

    # -- planning --------------------------------------------------------------------------
    def warm_up(self) -> float:
        """Load every compiled kernel a replan uses (numba's on-disk cache) on a small map; seconds taken.

        A process's first plan otherwise pays ~0.7 s of loading on top of the search (the first
        goal through the ROS 2 node: 1.2 s against 0.5 s for the next ones), and its first obstacle
        the field repair's. The node calls it before it creates its publishers and subscriptions
        (run beside them, it delayed their discovery by ~2.4 s in 3 of 5 starts, and a goal that
        came meanwhile still waited for it). Plans with this planner's settings (mode, K, weights)
        a cold plan, a pose replan on the cached field, an obstacle repair and the waypoints of a
        route, on a 48 x 48 map with a wall (pooled too when this map's alternatives are), in a
        throwaway cache, then pages in this map's search arrays (:meth:`PlanCache.prepare`): the
        planner's costmap, pose, goal and field are left alone.
        """
        t0 = time.perf_counter()
        n = 48
        cost = np.full((n, n), 0.3)
        cost[8:40, 22:26] = self.lethal  # a wall: the distinct mode finds a route on each side
        cache = PlanCache()
        settings = self.settings
        if pool_factor(self.cost.shape, settings.alt_cells) > 1:  # this map's alternatives are pooled: so these
            settings = replace(settings, alt_cells=(n // 2) ** 2)
        start, goal = (n - 3, 2), (2, n - 3)
        best = plan_with(cost, start, goal, settings, cache=cache)[0].cells
        plan_with(cost, tuple(int(v) for v in best[3]), goal, settings, cache=cache)  # the cached field
        r, c = (int(v) for v in best[len(best) // 2])
        cost[max(0, r - 1) : r + 2, max(0, c - 1) : c + 2] = self.lethal  # an obstacle: the field repair
        cells = plan_with(cost, start, goal, settings, cache=cache)[0].cells
        grid = replace(self.grid, width=n, height=n)
        route_waypoints(cells, grid, self.spacing_m, self.utm_crs, cost=cost, lethal=self.lethal)
        self.cache.prepare(self.cost.shape)  # the search arrays of this map, paged in before the first plan
        return time.perf_counter() - t0

    def plan(self) -> list[Route]:
        """K routes (best first) from the pose to the goal; InputError if unset or unreachable."""
        if self.pose is None or self.goal is None:
            raise InputError(f"replan: {'pose' if self.pose is None else 'goal'} not set")
        start = self._snap(self.pose, "pose")
        goal = self._snap(self.goal, "goal")
        self.snapped = {"pose": start if start != self.pose else None, "goal": goal if goal != self.goal else None}
        paths = plan_with(self.cost, start, goal, self.settings, cache=self.cache)
        if not paths:
            raise NoPathFound(
                f"replan: goal cell {goal} is unreachable from pose cell {start} (lethal terrain in between)"
            )
        routes = []
        for i, p in enumerate(paths):
            length = path_length(p.cells, self.res_m)
            cells_len = length / self.res_m
            # The objective is sum((mean of end costs + length_weight) * step): its per-cell mean
            # minus length_weight is exactly path_mean_cost for an 8-connected route, in O(1).
            mean = (
                float(p.cost) / cells_len - self.length_weight if cells_len > 0 else float(self.cost[tuple(p.cells[0])])
            )
            routes.append(Route(
                rank=i, cells=p.cells, cost=float(p.cost), length_m=length,
                mean_cost=mean,
                cost_per_m=float(p.cost) * self.res_m / length if length > 0 else 0.0,
                # the costmap the route was planned on: no waypoint segment may cross its blocked cells
                waypoints=route_waypoints(p.cells, self.grid, self.spacing_m, self.utm_crs, cost=self.cost,
                                          lethal=self.lethal),
            ))
        return routes


def check_plan_args(k: int, spacing_m: float, snap_radius_m: float) -> None:
    """InputError for planner settings that cannot work (no route, no waypoints, a negative radius)."""
    if not (isinstance(k, int) and k >= 1):
        raise InputError(f"--k: need at least one route, got {k}")
    if not (math.isfinite(spacing_m) and spacing_m > 0):
        raise InputError(f"--spacing: must be a positive number of metres, got {spacing_m}")
    if not (math.isfinite(snap_radius_m) and snap_radius_m >= 0):
        raise InputError(f"--snap-radius: must be a number of metres >= 0, got {snap_radius_m}")


