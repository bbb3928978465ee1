"""Replanning on a fixed costmap without the network: the JSON-lines loop and its CLI (no torch).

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
written by ``deploy.onboard``: ``lightning-trav replan --costmap OUT/costmap.tif``.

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
from typing import IO

import numpy as np

# The planner object lives in deploy.replanner; it is importable from here too (its first home).
from lightning_trav_deploy.replanner import (  # noqa: F401
    DEFAULT_SPACING_M,
    Replanner,
    Route,
    check_plan_args,
    check_projected,
    position_to_cell,
)

from lightning_trav import InputError
from lightning_trav.cli.parsers import command_parser
from lightning_trav.cli_errors import run_cli
from lightning_trav.geo.crs import transformer
from lightning_trav.planning import DEFAULTS, MODES

MAX_LINE_BYTES = 1 << 20  # one message; a longer line is answered with an error and skipped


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


def build_parser() -> argparse.ArgumentParser:
    """Argument parser of the replan CLI."""
    ap = command_parser("replan", description=cli.__doc__)
    ap.add_argument("--costmap", required=True, help="float32 costmap GeoTIFF written by `lightning-trav onboard`")
    ap.add_argument("--k", type=arg_type(int, 1, "at least 1 route"), default=DEFAULTS.k)
    ap.add_argument("--mode", choices=MODES, default=DEFAULTS.mode)
    ap.add_argument("--length-weight", type=arg_type(float, 0, ">= 0"), default=None,
                    help="planner length term per cell (default: the one the costmap records from its model's "
                    f"calibration, else {DEFAULTS.length_weight:g})")
    ap.add_argument("--spacing", type=arg_type(float, 0, "> 0 m", strict=True), default=DEFAULT_SPACING_M,
                    help="waypoint spacing (m)")
    ap.add_argument("--snap-radius", type=arg_type(float, 0, ">= 0 m"), default=DEFAULTS.snap_radius_m,
                    help="max snap of pose/goal off lethal cells (m)")
    return ap


def costmap_planner(args: argparse.Namespace) -> Replanner:
    """The Replanner of ``--costmap`` at its recorded calibrated length weight (``--length-weight`` over it)."""
    from lightning_trav.runtime.costmap_io import costmap_calibration, read_costmap

    cost, grid = read_costmap(args.costmap)
    check_projected(grid, args.costmap)
    # the cost is already calibrated (onboard wrote it); its record says the length weight to plan it at
    length_weight = costmap_calibration(args.costmap).planner_length_weight(DEFAULTS.length_weight, args.length_weight)
    return Replanner(cost, grid, k=args.k, mode=args.mode, spacing_m=args.spacing, snap_radius_m=args.snap_radius,
                     length_weight=length_weight)


def cli(argv: list[str] | None = None) -> int:
    """Replan on a written costmap: JSON-lines pose, goal and obstacle messages in, routes out (no torch)."""
    args = build_parser().parse_args(argv)

    def run() -> int:
        if sys.stdout is None:  # started with its stdout closed (`>&-`): no reply could be sent
            raise InputError("stdout: closed; replan writes its replies there (redirect it, e.g. > replies.jsonl)")
        return serve(costmap_planner(args), sys.stdin, sys.stdout)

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
