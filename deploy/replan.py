"""Replanning on a fixed costmap without the network: Python API and a JSON-lines loop (no torch).

A local planner sends ``pose``, ``goal`` and ``obstacle`` messages (one JSON object per line
on stdin) and gets a ``route`` reply (or an ``error`` reply; the loop keeps running) on stdout::

    {"type": "pose", "x": E, "y": N}               UTM easting/northing (the waypoint CSV's CRS)
    {"type": "goal", "lat": LAT, "lon": LON}       or WGS84
    {"type": "obstacle", "x": E, "y": N, "radius": R_m [, "cost": 1.0]}   lethal disk by default
    {"type": "clear_obstacles"} | {"type": "plan"} | {"type": "quit"}

Each pose/goal/obstacle message replans once both pose and goal are known (else ``ack``).
Fallbacks: a pose or goal on lethal terrain is snapped to the nearest traversable cell within
``snap_radius_m`` (reported in the reply's ``snapped``: ``{"pose": null | {"utm": [E, N],
"distance_m": d}, "goal": ...}``); beyond it, an error. Run standalone on the costmap GeoTIFF
written by ``deploy.onboard``: ``python -m deploy.replan --costmap OUT/costmap.tif``.

The loop survives any line: a line over ``MAX_LINE_BYTES``, invalid UTF-8 (read as bytes,
whatever the locale), JSON nested too deeply, or a value of the wrong type each get an
``error`` reply and the next line is read; a closed stdout ends the loop quietly.
"""

from __future__ import annotations

import argparse
import io
import json
import math
import sys
import time
import traceback
from collections.abc import Iterator
from dataclasses import dataclass
from typing import IO

import numpy as np
from rasterio.crs import CRS

from deploy.waypoints import Waypoints, route_waypoints, utm_crs_of
from lightning_trav import InputError
from lightning_trav.cli_errors import run_cli
from lightning_trav.geo.crs import linear_unit_to_metres, transformer
from lightning_trav.geo.grid import SceneGrid
from lightning_trav.planning import PlanCache, plan_routes, snap_to_traversable
from lightning_trav.planning.metrics import path_length

MAX_LINE_BYTES = 1 << 20  # one message; a longer line is answered with an error and skipped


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


def position_to_cell(grid: SceneGrid, utm_crs: CRS, x: float, y: float, *, lonlat: bool = False,
                     what: str = "point") -> tuple[int, int]:
    """Cell of a UTM (x=easting, y=northing in ``utm_crs``) or WGS84 (x=lon, y=lat) position; InputError off the grid."""
    if not (math.isfinite(x) and math.isfinite(y)):
        raise InputError(f"{what}: non-finite coordinates ({x}, {y})")
    gx, gy = transformer(4326 if lonlat else utm_crs, grid.crs).transform(x, y)
    r, c = grid.world_to_cell(gx, gy)
    r, c = int(r), int(c)
    if not grid.contains_cell(r, c):
        unit = "lon/lat" if lonlat else f"UTM EPSG:{utm_crs.to_epsg()}"
        left, bottom, right, top = grid.bounds
        raise InputError(
            f"{what}: ({x:.6f}, {y:.6f}) {unit} is outside the costmap "
            f"(bounds {left:.1f}, {bottom:.1f}, {right:.1f}, {top:.1f} in the map CRS)"
        )
    return r, c


class Replanner:
    """K distinct routes from the current pose to the goal on a costmap with injectable obstacles."""

    def __init__(
        self,
        costmap: np.ndarray,
        grid: SceneGrid,
        *,
        k: int = 4,
        mode: str = "distinct",
        lethal: float = 1.0,
        length_weight: float = 0.05,
        spacing_m: float = 10.0,
        snap_radius_m: float = 3.0,
        utm_crs: CRS | None = None,
        **planner_kw,
    ) -> None:
        # float64, as the benchmark plans: 1 - T for T ~ 1e-8 must stay below lethal (in float32 it is 1.0)
        cost = np.asarray(costmap, dtype=np.float64)
        if cost.shape != grid.shape:
            raise InputError(f"costmap: shape {cost.shape} does not match its grid {grid.shape}")
        check_projected(grid, "costmap")
        check_plan_args(k, spacing_m, snap_radius_m)
        self.base = cost.copy()
        self.cost = cost.copy()  # base with the obstacles burnt in; what the planner sees
        self.grid = grid
        self.k, self.mode, self.lethal, self.length_weight = k, mode, lethal, length_weight
        self.spacing_m = spacing_m
        self.planner_kw = planner_kw
        self.metres_per_unit = linear_unit_to_metres(grid.crs)
        self.res_m = grid.res * self.metres_per_unit
        self.snap_cells = snap_radius_m / self.res_m
        self.utm_crs = utm_crs or utm_crs_of(grid)
        self.pose: tuple[int, int] | None = None
        self.goal: tuple[int, int] | None = None
        self.obstacles: list[dict] = []
        self.snapped: dict[str, tuple[int, int] | None] = {"pose": None, "goal": None}  # cells of the last plan
        self.cache = PlanCache()  # the goal's cost-to-go field across replans (same routes, faster)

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
    def add_obstacle(self, x: float, y: float, radius: float, *, lonlat: bool = False, cost: float | None = None) -> int:
        """Burn a disk of ``radius`` metres (cost ``cost``, default lethal) into the costmap; cells changed."""
        if not (radius > 0 and math.isfinite(radius)):
            raise InputError(f"obstacle: radius must be a positive number of metres, got {radius}")
        r0, c0 = self.to_cell(x, y, lonlat=lonlat, what="obstacle")
        value = self.lethal if cost is None else float(cost)
        if not 0 <= value:
            raise InputError(f"obstacle: cost must be >= 0, got {value}")
        rc = radius / self.res_m
        k = math.ceil(rc)
        h, w = self.grid.shape
        ra, rb, ca, cb = max(0, r0 - k), min(h, r0 + k + 1), max(0, c0 - k), min(w, c0 + k + 1)
        rr, cc = np.mgrid[ra:rb, ca:cb]
        # A cell is hit when any part of it is within the radius (centre distance - half a diagonal).
        disk = np.hypot(rr - r0, cc - c0) <= rc + 0.5 * math.sqrt(2.0)
        win = self.cost[ra:rb, ca:cb]
        before = win.copy()
        np.copyto(win, np.maximum(np.nan_to_num(win, nan=value), value), where=disk)
        self.obstacles.append({"row": r0, "col": c0, "radius_m": radius, "cost": value})
        return int((win != before).sum())

    def clear_obstacles(self) -> None:
        """Back to the network's costmap."""
        self.cost = self.base.copy()
        self.obstacles.clear()

    # -- planning --------------------------------------------------------------------------
    def plan(self) -> list[Route]:
        """K routes (best first) from the pose to the goal; InputError if unset or unreachable."""
        if self.pose is None or self.goal is None:
            raise InputError(f"replan: {'pose' if self.pose is None else 'goal'} not set")
        start = self._snap(self.pose, "pose")
        goal = self._snap(self.goal, "goal")
        self.snapped = {"pose": start if start != self.pose else None, "goal": goal if goal != self.goal else None}
        paths = plan_routes(self.cost, start, goal, k=self.k, mode=self.mode, length_weight=self.length_weight,
                            lethal=self.lethal, cache=self.cache, **self.planner_kw)
        if not paths:
            raise InputError(f"replan: goal cell {goal} is unreachable from pose cell {start} (lethal terrain in between)")
        routes = []
        for i, p in enumerate(paths):
            length = path_length(p.cells, self.res_m)
            cells_len = length / self.res_m
            # The objective is sum((mean of end costs + length_weight) * step): its per-cell mean
            # minus length_weight is exactly path_mean_cost for an 8-connected route, in O(1).
            mean = float(p.cost) / cells_len - self.length_weight if cells_len > 0 else float(self.cost[tuple(p.cells[0])])
            routes.append(Route(
                rank=i, cells=p.cells, cost=float(p.cost), length_m=length,
                mean_cost=mean,
                cost_per_m=float(p.cost) * self.res_m / length if length > 0 else 0.0,
                waypoints=route_waypoints(p.cells, self.grid, self.spacing_m, self.utm_crs),
            ))
        return routes


# -- JSON lines ------------------------------------------------------------------------------
def check_plan_args(k: int, spacing_m: float, snap_radius_m: float) -> None:
    """InputError for planner settings that cannot work (no route, no waypoints, a negative radius)."""
    if not (isinstance(k, int) and k >= 1):
        raise InputError(f"--k: need at least one route, got {k}")
    if not (math.isfinite(spacing_m) and spacing_m > 0):
        raise InputError(f"--spacing: must be a positive number of metres, got {spacing_m}")
    if not (math.isfinite(snap_radius_m) and snap_radius_m >= 0):
        raise InputError(f"--snap-radius: must be a number of metres >= 0, got {snap_radius_m}")


def _number(msg: dict, key: str) -> float:
    v = msg[key]
    if isinstance(v, bool) or not isinstance(v, (int, float, str)):
        raise InputError(f"{msg.get('type')}: '{key}' must be a number, got {type(v).__name__}")
    try:
        return float(v)
    except ValueError:
        raise InputError(f"{msg.get('type')}: '{key}' must be a number, got {v!r}") from None


def _xy(msg: dict) -> tuple[float, float, bool]:
    if "lat" in msg and "lon" in msg:
        return _number(msg, "lon"), _number(msg, "lat"), True
    if "x" in msg and "y" in msg:
        return _number(msg, "x"), _number(msg, "y"), False
    raise InputError(f"{msg.get('type')}: needs 'x','y' (UTM) or 'lat','lon'")


def _snapped_reply(planner: Replanner) -> dict:
    out = {}
    for what, cell in planner.snapped.items():
        if cell is None:
            out[what] = None
            continue
        orig = planner.pose if what == "pose" else planner.goal
        x, y = planner.grid.cell_to_world(cell[0], cell[1])
        e, n = transformer(planner.grid.crs, planner.utm_crs).transform(x, y)
        dist = math.hypot(cell[0] - orig[0], cell[1] - orig[1]) * planner.res_m
        out[what] = {"utm": [round(float(e), 4), round(float(n), 4)], "distance_m": round(dist, 3)}
    return out


def route_reply(routes: list[Route], planner: Replanner, seconds: float) -> dict:
    """The ``route`` message: every alternative with UTM and lon/lat waypoints, best first."""
    out = []
    for r in routes:
        wp = r.waypoints
        out.append({**r.summary(), "utm": np.stack([wp.easting, wp.northing], 1).round(4).tolist(),
                    "lonlat": np.stack([wp.lon, wp.lat], 1).round(9).tolist()})
    return {"type": "route", "utm_epsg": planner.utm_crs.to_epsg(), "plan_s": round(seconds, 4),
            "obstacles": len(planner.obstacles), "snapped": _snapped_reply(planner), "routes": out}


def handle(planner: Replanner, msg: dict) -> dict | None:
    """Apply one message; the reply (None for ``quit``)."""
    kind = msg.get("type")
    if kind == "quit":
        return None
    if kind == "pose":
        planner.set_pose(*_xy(msg)[:2], lonlat=_xy(msg)[2])
    elif kind == "goal":
        planner.set_goal(*_xy(msg)[:2], lonlat=_xy(msg)[2])
    elif kind == "obstacle":
        x, y, ll = _xy(msg)
        if "radius" not in msg:
            raise InputError("obstacle: needs 'radius' (metres)")
        cost = None if msg.get("cost") is None else _number(msg, "cost")
        planner.add_obstacle(x, y, _number(msg, "radius"), lonlat=ll, cost=cost)
    elif kind == "clear_obstacles":
        planner.clear_obstacles()
    elif kind != "plan":
        raise InputError(f"message: unknown type {kind!r} (pose, goal, obstacle, clear_obstacles, plan, quit)")
    if planner.pose is None or planner.goal is None:
        return {"type": "ack", "of": kind, "need": "pose" if planner.pose is None else "goal"}
    t0 = time.perf_counter()
    routes = planner.plan()
    return route_reply(routes, planner, time.perf_counter() - t0)


def _lines(stdin: IO) -> Iterator[bytes | None]:
    """Raw lines of at most MAX_LINE_BYTES (None for a longer one, whose rest is skipped)."""
    src = getattr(stdin, "buffer", stdin)  # bytes whatever the locale: one bad byte spoils one line
    while True:
        line = src.readline(MAX_LINE_BYTES + 1)
        if not line:
            return
        if isinstance(line, str):
            line = line.encode("utf-8", "surrogateescape")
        if len(line) > MAX_LINE_BYTES and not line.endswith(b"\n"):
            while True:  # skip to the end of the over-long line
                rest = src.readline(MAX_LINE_BYTES)
                if not rest or (rest.endswith(b"\n") if isinstance(rest, bytes) else rest.endswith("\n")):
                    break
            yield None
            continue
        yield line


def _reply_to(planner: Replanner, raw: bytes | None) -> tuple[dict | None, bool]:
    """(reply, is_error) for one raw line; reply None means ``quit``."""
    if raw is None:
        return {"type": "error", "message": f"message: line longer than {MAX_LINE_BYTES} bytes, skipped"}, True
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        return {"type": "error", "message": f"message: invalid UTF-8 at byte {exc.start}"}, True
    try:
        msg = json.loads(text)
        if not isinstance(msg, dict):
            raise InputError("message: expected a JSON object")
        return handle(planner, msg), False
    except json.JSONDecodeError as exc:
        return {"type": "error", "message": f"message: invalid JSON ({exc.msg})"}, True
    except RecursionError:
        return {"type": "error", "message": "message: JSON nested too deeply"}, True
    except (InputError, ValueError, TypeError, KeyError, OverflowError) as exc:
        return {"type": "error", "message": str(exc)}, True
    except Exception as exc:  # noqa: BLE001 - a bug must not stop the robot's planner; it is logged
        traceback.print_exc(file=sys.stderr)
        return {"type": "error", "message": f"internal error: {type(exc).__name__}: {exc}"}, True


def serve(planner: Replanner, stdin: IO, stdout: IO[str]) -> int:
    """Read messages line by line until EOF, ``quit`` or a closed stdout; one reply line per message."""
    for raw in _lines(stdin):
        if raw is not None and not raw.strip():
            continue
        reply, _ = _reply_to(planner, raw)
        if reply is None:
            break
        try:
            stdout.write(json.dumps(reply) + "\n")
            stdout.flush()
        except BrokenPipeError:
            _quiet(stdout)
            print("replan: stdout closed, stopping", file=sys.stderr)
            return 0
    return 0


def _quiet(stdout: IO) -> None:
    """Point a closed stdout at /dev/null so the interpreter's final flush does not raise."""
    import os

    try:
        fd = stdout.fileno()
    except (OSError, ValueError, io.UnsupportedOperation):
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, fd)
    os.close(devnull)


def cli(argv: list[str] | None = None) -> int:
    """Replan on a written costmap: JSON-lines pose, goal and obstacle messages in, routes out (no torch)."""
    from lightning_trav.runtime.costmap_io import read_costmap

    ap = argparse.ArgumentParser(prog="python -m deploy.replan", description=cli.__doc__)
    ap.add_argument("--costmap", required=True, help="float32 costmap GeoTIFF written by deploy.onboard")
    ap.add_argument("--k", type=arg_type(int, 1, "at least 1 route"), default=4)
    ap.add_argument("--mode", choices=("distinct", "exact"), default="distinct")
    ap.add_argument("--spacing", type=arg_type(float, 0, "> 0 m", strict=True), default=10.0,
                    help="waypoint spacing (m)")
    ap.add_argument("--snap-radius", type=arg_type(float, 0, ">= 0 m"), default=3.0,
                    help="max snap of pose/goal off lethal cells (m)")
    args = ap.parse_args(argv)

    def run() -> int:
        cost, grid = read_costmap(args.costmap)
        check_projected(grid, args.costmap)
        planner = Replanner(cost, grid, k=args.k, mode=args.mode, spacing_m=args.spacing, snap_radius_m=args.snap_radius)
        return serve(planner, sys.stdin, sys.stdout)

    return run_cli(run)


def arg_type(kind: type, low: float, text: str, strict: bool = False):
    """Argparse ``type=``: a finite ``kind`` >= ``low`` (> with ``strict``), else a usage error."""

    def parse(value: str):
        try:
            v = kind(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {value!r}") from None
        if not math.isfinite(v) or v < low or (strict and v == low):
            raise argparse.ArgumentTypeError(f"must be {text}, got {value}")
        return v

    return parse


if __name__ == "__main__":
    sys.exit(cli())
