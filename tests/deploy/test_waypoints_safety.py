"""Waypoint segments never cross a lethal or unknown cell: the line-of-sight repair and every writer of routes.

The maps are L-shaped: a route goes around the corner of a blocked block, where waypoints
resampled every ``spacing`` metres would be joined by a chord through the block.
"""

from __future__ import annotations

import csv
import io
import json

import numpy as np
import pytest
from lightning_trav_deploy.onboard import cli as onboard_cli
from lightning_trav_deploy.replan import Replanner, serve
from lightning_trav_deploy.waypoints import route_waypoints
from lxml import etree
from rasterio.crs import CRS

from lightning_trav.geo.crs import from_wgs84, transformer
from lightning_trav.geo.grid import SceneGrid
from lightning_trav.geo.raster_io import read_geotiff, write_geotiff
from lightning_trav.planning.line_of_sight import segment_cells, segment_clear
from tests.helpers.scenes import make_prepared_scene

GRID = SceneGrid(CRS.from_epsg(26910), 500_000.0, 4_900_000.0, 1.0, 40, 40)  # 40 m x 40 m, 1 m cells
START, GOAL = (5, 5), (35, 35)  # either side of the block's corner at (30, 10)


def l_costmap(fill: float = 1.0) -> np.ndarray:
    """Free ground with a blocked block over the upper right (rows < 30, cols >= 10): the route goes around (29, 10)."""
    cost = np.full(GRID.shape, 0.1)
    cost[:30, 10:] = fill
    return cost


def to_rowcol(grid: SceneGrid, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(N, 2) continuous (row, col) of scene-CRS points (cell (r, c) spans [r, r + 1] x [c, c + 1])."""
    r, c = grid.world_to_pixel(np.asarray(x, np.float64), np.asarray(y, np.float64))
    return np.stack([np.asarray(r), np.asarray(c)], axis=1)


def on_one_move(a: np.ndarray, b: np.ndarray, tol: float = 1e-6) -> bool:
    """Both ends on the straight move between the centres of two neighbouring cells (a planner's own move)."""
    r0, c0 = np.floor(0.5 * (a + b) - 0.5).astype(int)  # the 2x2 block of cell centres around the midpoint
    centres = [np.array([r0 + i + 0.5, c0 + j + 0.5]) for i in (0, 1) for j in (0, 1)]
    for k, p in enumerate(centres):
        for q in centres[k + 1:]:
            d = q - p
            off = [np.hypot(*(p + np.clip(np.dot(x - p, d) / np.dot(d, d), 0, 1) * d - x)) for x in (a, b)]
            if max(off) <= tol:
                return True
    return False


def crossings(pts: np.ndarray, blocked: np.ndarray, tol: float = 1e-6, exact: bool = True) -> list[int]:
    """Indices of the segments of ``pts`` (row, col) that enter a blocked cell.

    Two independent checks: dense sampling (a point more than ``tol`` inside a blocked cell)
    and, with ``exact`` (points at full precision), the exact traversal of every touched cell
    (corners and edges included), where only a segment on one move between neighbouring cell
    centres (the grid path's own moves) may graze one.
    """
    bad = []
    t = np.linspace(0.0, 1.0, 4001)[:, None]
    h, w = blocked.shape
    for i in range(len(pts) - 1):
        s = pts[i] + t * (pts[i + 1] - pts[i])
        r, c = np.floor(s[:, 0]).astype(int), np.floor(s[:, 1]).astype(int)
        inside = ((s[:, 0] - r) > tol) & ((s[:, 0] - r) < 1 - tol) & ((s[:, 1] - c) > tol) & ((s[:, 1] - c) < 1 - tol)
        r, c = np.clip(r, 0, h - 1), np.clip(c, 0, w - 1)
        hit = bool((inside & blocked[r, c]).any())
        if exact and not hit:
            cc = segment_cells(pts[i], pts[i + 1])
            touched = blocked[np.clip(cc[:, 0], 0, h - 1), np.clip(cc[:, 1], 0, w - 1)].any()
            hit = bool(touched) and not on_one_move(pts[i], pts[i + 1])
        if hit:
            bad.append(i)
    return bad


def test_segment_cells_is_the_closed_supercover() -> None:
    rng = np.random.default_rng(0)
    for _ in range(100):
        a, b = rng.uniform(0, 12, 2), rng.uniform(0, 12, 2)
        if rng.random() < 0.3:  # grid-aligned ends: edges and corners exactly on the segment
            a, b = np.round(2 * a) / 2, np.round(2 * b) / 2
        got = {tuple(x) for x in segment_cells(a, b).tolist()}
        t = np.linspace(0, 1, 10001)[:, None]
        s = a + t * (b - a)
        near = np.concatenate([np.floor(s + [dr, dc]) for dr in (-1e-7, 1e-7) for dc in (-1e-7, 1e-7)]).astype(int)
        key = np.unique((near[:, 0] + 100) * 1000 + near[:, 1] + 100)  # cells as one int: a fast unique
        want = {(int(k // 1000) - 100, int(k % 1000) - 100) for k in key}
        assert want <= got, (a, b, want - got)  # nothing touched is missed
        for r, c in got - want:  # and what else is listed is touched (within rounding of the sampling)
            lo = np.array([r, c], float)
            d = np.max(np.maximum(np.maximum(lo - s, s - lo - 1), 0), axis=1).min()
            assert d < 1e-3, (a, b, (r, c))
    # a diagonal move through a corner touches all four cells there; along a grid line both sides
    assert {tuple(x) for x in segment_cells((0.5, 0.5), (1.5, 1.5)).tolist()} == {(0, 0), (0, 1), (1, 0), (1, 1)}
    assert {tuple(x) for x in segment_cells((1.0, 0.2), (1.0, 0.8)).tolist()} == {(0, 0), (1, 0)}
    cost = np.zeros((3, 3))
    cost[0, 1] = np.nan  # unknown blocks line of sight like lethal does
    assert not segment_clear(cost, (0.5, 0.5), (1.5, 1.5)) and segment_clear(cost, (0.5, 0.5), (2.5, 0.5))
    assert not segment_clear(cost, (0.5, 0.5), (0.5, 3.5))  # off the grid


def test_plain_resampling_cuts_the_lethal_corner() -> None:
    # The map is a real case: without the costmap, a chord crosses the block (what the fix is for).
    rp = Replanner(l_costmap(), GRID, k=1, spacing_m=10.0)
    rp.set_pose_cell(START)
    rp.set_goal_cell(GOAL)
    cells = rp.plan()[0].cells
    plain = route_waypoints(cells, GRID, 10.0, cost=None)
    assert crossings(to_rowcol(GRID, plain.easting, plain.northing), ~(l_costmap() < 1.0))


@pytest.mark.parametrize("fill", [1.0, np.nan], ids=["lethal", "unknown"])
@pytest.mark.parametrize("spacing", [3.0, 7.0, 10.0, 25.0])
def test_replanner_waypoints_never_cross_a_blocked_cell(fill: float, spacing: float) -> None:
    cost = l_costmap(fill)
    blocked = ~(cost < 1.0)
    rp = Replanner(cost, GRID, k=3, spacing_m=spacing)
    rp.set_pose_cell(START)
    rp.set_goal_cell(GOAL)
    for r in rp.plan():
        wp = r.waypoints
        pts = to_rowcol(GRID, wp.easting, wp.northing)
        assert crossings(pts, blocked) == [], (spacing, r.rank)
        # the plain resampling is all kept, in order; what was added are grid-path cell centres
        plain = route_waypoints(r.cells, GRID, spacing, cost=None)
        idx = [int(np.flatnonzero((wp.easting == e) & (wp.northing == n))[0])
               for e, n in zip(plain.easting, plain.northing)]
        assert idx == sorted(idx) and idx[0] == 0 and idx[-1] == len(wp) - 1
        added = np.setdiff1d(np.arange(len(wp)), idx)
        centres = {tuple(x) for x in (r.cells + 0.5).tolist()}
        assert all(tuple(np.round(pts[i], 6)) in centres for i in added)


def test_a_feet_grid_is_checked_in_its_own_cells() -> None:
    # Oregon Lambert in feet (the Autzen CRS): spacing in UTM metres, line of sight in the grid's cells.
    grid = SceneGrid(CRS.from_epsg(2992), 636_000.0, 849_000.0, 3.28084, 40, 40)
    cost = l_costmap()
    rp = Replanner(cost, grid, k=2, spacing_m=10.0)
    rp.set_pose_cell(START)
    rp.set_goal_cell(GOAL)
    for r in rp.plan():
        wp = r.waypoints
        pts = to_rowcol(grid, *transformer(wp.utm_crs, grid.crs).transform(wp.easting, wp.northing))
        assert crossings(pts, ~(cost < 1.0)) == [], r.rank


def test_a_route_with_nothing_in_the_way_keeps_its_spacing() -> None:
    cost = l_costmap()
    cost[:30, 10:] = 0.1  # the block is gone: no vertex to add
    rp = Replanner(cost, GRID, k=1, spacing_m=5.0)
    rp.set_pose_cell(START)
    rp.set_goal_cell(GOAL)
    r = rp.plan()[0]
    plain = route_waypoints(r.cells, GRID, 5.0, cost=None)
    np.testing.assert_array_equal(r.waypoints.easting, plain.easting)
    np.testing.assert_array_equal(r.waypoints.northing, plain.northing)


def test_replan_replies_never_cross_a_blocked_cell() -> None:
    cost = l_costmap()
    rp = Replanner(cost, GRID, k=3, spacing_m=10.0)
    xs, ys = GRID.cell_to_world(np.array([START[0], GOAL[0]]), np.array([START[1], GOAL[1]]))
    msgs = [{"type": "pose", "x": float(xs[0]), "y": float(ys[0])},
            {"type": "goal", "x": float(xs[1]), "y": float(ys[1])},
            {"type": "obstacle", "x": float(xs[0]) + 12.0, "y": float(ys[0]) - 28.0, "radius": 2.0}]
    out = io.StringIO()
    serve(rp, io.StringIO("\n".join(json.dumps(m) for m in msgs) + "\n"), out)
    replies = [json.loads(line) for line in out.getvalue().splitlines()]
    assert [r["type"] for r in replies] == ["ack", "route", "route"]
    for reply, blocked in ((replies[1], ~(cost < 1.0)), (replies[2], ~(rp.cost < 1.0))):
        for route in reply["routes"]:
            utm = np.array(route["utm"])  # rounded to 0.1 mm
            assert crossings(to_rowcol(GRID, utm[:, 0], utm[:, 1]), blocked, 1e-3, exact=False) == [], route["rank"]


def l_scene(tmp_path) -> tuple:
    """A prepared 64 m scene that is OSM water but for an L-shaped corridor 3 m wide, no mapped ways across it."""
    sc = make_prepared_scene(tmp_path / "scenes", "l0", 0, size=64)
    water, grid = read_geotiff(sc / "osm_water.tif")
    water[:] = 1
    water[4:7, 4:60] = 0  # east along row 5, then
    water[4:60, 57:60] = 0  # south along column 58
    write_geotiff(sc / "osm_water.tif", water, grid)
    for way in ("osm_road", "osm_track", "osm_path"):  # a way across water would stay passable
        a, g = read_geotiff(sc / f"{way}.tif")
        write_geotiff(sc / f"{way}.tif", np.zeros_like(a), g)
    return sc, grid


def test_onboard_outputs_never_cross_a_blocked_cell(tiny_model, tmp_path) -> None:
    sc, grid = l_scene(tmp_path)
    (x0, x1), (y0, y1) = grid.cell_to_world(np.array([5, 58]), np.array([5, 58]))
    out = tmp_path / "out"
    assert onboard_cli(["--model", str(tiny_model), "--scene", str(sc), "--start-utm", f"{float(x0)!r},{float(y0)!r}",
                        "--goal-utm", f"{float(x1)!r},{float(y1)!r}", "--out", str(out), "--k", "3", "--spacing", "10",
                        "--no-png"]) == 0
    codes, _ = read_geotiff(out / "costmap_nav2.tif")
    blocked = codes >= 254  # Nav2 lethal / unknown: what the constraints made of the water
    assert blocked.sum() == 64 * 64 - 3 * 56 - 3 * 53
    gj = json.loads((out / "route.geojson").read_text())
    lines = [f for f in gj["features"] if f["properties"]["kind"] == "route"]
    assert lines
    for f in lines:
        lon, lat = np.array(f["geometry"]["coordinates"]).T
        assert crossings(to_rowcol(grid, *from_wgs84(grid.crs, lon, lat)), blocked) == [], f["properties"]
    ns = {"g": "http://www.topografix.com/GPX/1/1"}
    for rte in etree.parse(str(out / "route.gpx")).findall(".//g:rte", ns):
        pts = rte.findall("g:rtept", ns)
        lat = np.array([float(p.get("lat")) for p in pts])
        lon = np.array([float(p.get("lon")) for p in pts])
        pts_rc = to_rowcol(grid, *from_wgs84(grid.crs, lon, lat))
        assert crossings(pts_rc, blocked, 1e-3, exact=False) == []  # 9 decimals: dense sampling only
    rows = list(csv.DictReader((out / "route.csv").read_text().splitlines()))
    e = np.array([float(r["easting"]) for r in rows])
    n = np.array([float(r["northing"]) for r in rows])
    assert crossings(to_rowcol(grid, e, n), blocked) == []

