"""Replanning: an injected obstacle is avoided, the goal still reached, errors are clear; JSON lines."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest
from lightning_trav_deploy.replan import Replanner, serve
from rasterio.crs import CRS

from lightning_trav import InputError
from lightning_trav.geo.crs import to_wgs84
from lightning_trav.geo.grid import SceneGrid
from lightning_trav.planning import DEFAULTS

GRID = SceneGrid(CRS.from_epsg(26910), 500_000.0, 4_900_000.0, 1.0, 60, 40)  # 60 m x 40 m, 1 m cells


def corridor_costmap() -> np.ndarray:
    """Cheap straight corridor along row 20, moderate cost elsewhere, a lethal wall at the top."""
    c = np.full(GRID.shape, 0.5, np.float32)
    c[18:23, :] = 0.05
    c[:3, :] = 1.0
    return c


def world(r: float, c: float) -> tuple[float, float]:
    x, y = GRID.cell_to_world(r, c)
    return float(x), float(y)


def test_obstacle_is_avoided_and_goal_still_reached() -> None:
    rp = Replanner(corridor_costmap(), GRID, k=2, spacing_m=5.0)
    rp.set_pose(*world(20, 2))
    rp.set_goal(*world(20, 57))
    before = rp.plan()
    assert tuple(before[0].cells[0]) == (20, 2) and tuple(before[0].cells[-1]) == (20, 57)
    ox, oy = world(20, 30)
    assert np.min(np.hypot(*(before[0].cells - [20, 30]).T)) < 1.0  # the old route runs through it
    changed = rp.add_obstacle(ox, oy, radius=4.0)
    assert changed > 40
    after = rp.plan()
    best = after[0]
    assert tuple(best.cells[0]) == (20, 2) and tuple(best.cells[-1]) == (20, 57)
    assert np.min(np.hypot(*(best.cells - [20, 30]).T)) > 4.0  # stays out of the 4 m disk
    assert np.all(rp.cost[best.cells[:, 0], best.cells[:, 1]] < 1.0)
    assert best.length_m > before[0].length_m
    # the base (network) costmap is untouched; clearing restores the old route
    assert np.array_equal(rp.base, corridor_costmap())
    rp.clear_obstacles()
    assert np.array_equal(rp.plan()[0].cells, before[0].cells)


def test_errors_are_clear() -> None:
    rp = Replanner(corridor_costmap(), GRID, snap_radius_m=1.5)
    with pytest.raises(InputError, match="pose not set"):
        rp.plan()
    with pytest.raises(InputError, match="goal.*outside the costmap"):
        rp.set_goal(GRID.x0 - 10, GRID.y0)
    with pytest.raises(InputError, match="obstacle.*outside the costmap"):
        rp.add_obstacle(GRID.x0 + 1000, GRID.y0, 3.0)
    rp.set_goal(*world(20, 50))
    rp.set_pose(*world(0, 10))  # on the lethal wall, 3 rows deep: beyond the 1.5 m snap radius
    with pytest.raises(InputError, match="pose on lethal terrain"):
        rp.plan()
    rp.set_pose(*world(2, 10))  # one cell into the wall: snapped (documented fallback)
    assert tuple(rp.plan()[0].cells[0]) == (3, 10)
    wall = corridor_costmap()
    wall[:, 30:32] = 1.0  # lethal from top to bottom: goal unreachable
    rp2 = Replanner(wall, GRID)
    rp2.set_pose(*world(20, 5))
    rp2.set_goal(*world(20, 50))
    with pytest.raises(InputError, match="unreachable"):
        rp2.plan()


def test_jsonl_session() -> None:
    rp = Replanner(corridor_costmap(), GRID, k=2, spacing_m=5.0)
    gx, gy = world(20, 57)
    lon, lat = to_wgs84(GRID.crs, np.array([gx]), np.array([gy]))
    msgs = [
        {"type": "pose", "x": world(20, 2)[0], "y": world(20, 2)[1]},
        {"type": "goal", "lat": float(lat[0]), "lon": float(lon[0])},
        {"type": "obstacle", "x": world(20, 30)[0], "y": world(20, 30)[1], "radius": 4.0},
        {"type": "obstacle", "x": GRID.x0 + 500.0, "y": GRID.y0, "radius": 2.0},
        {"type": "bogus"},
    ]
    stdin = io.StringIO("\n".join(json.dumps(m) for m in msgs) + "\nnot json\n" + json.dumps({"type": "quit"}) + "\n")
    stdout = io.StringIO()
    assert serve(rp, stdin, stdout) == 0
    replies = [json.loads(line) for line in stdout.getvalue().splitlines()]
    assert [r["type"] for r in replies] == ["ack", "route", "route", "error", "error", "error"]
    r1, r2 = replies[1], replies[2]
    assert r1["utm_epsg"] == 26910 and r1["routes"][0]["utm"][0] == pytest.approx(list(world(20, 2)))
    assert r2["obstacles"] == 1 and r2["routes"][0]["length_m"] > r1["routes"][0]["length_m"]
    assert r2["routes"][0]["utm"][-1] == pytest.approx([gx, gy], abs=1e-6)  # still reaches the goal
    e = np.array(r2["routes"][0]["utm"])
    assert np.min(np.hypot(e[:, 0] - world(20, 30)[0], e[:, 1] - world(20, 30)[1])) > 4.0
    assert "outside the costmap" in replies[3]["message"]
    assert "unknown type" in replies[4]["message"] and "invalid JSON" in replies[5]["message"]


def test_replan_cli_on_written_costmap(tmp_path) -> None:
    import subprocess
    import sys
    from pathlib import Path

    from lightning_trav.runtime.costmap_io import write_costmaps

    f, _ = write_costmaps(tmp_path, corridor_costmap(), GRID)
    root = Path(__file__).resolve().parents[2]
    msgs = [{"type": "goal", "x": world(20, 57)[0], "y": world(20, 57)[1]},
            {"type": "pose", "x": world(20, 2)[0], "y": world(20, 2)[1]}]
    proc = subprocess.run([sys.executable, "-m", "lightning_trav_deploy.replan",
            "--costmap", str(f), "--k", "1"], cwd=root,
                          input="\n".join(json.dumps(m) for m in msgs), capture_output=True, text=True, timeout=120,
                          check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    replies = [json.loads(line) for line in proc.stdout.splitlines()]
    assert [r["type"] for r in replies] == ["ack", "route"]
    assert replies[1]["routes"][0]["length_m"] == pytest.approx(55.0)
    bad = subprocess.run([sys.executable, "-m", "lightning_trav_deploy.replan",
            "--costmap", str(tmp_path / "none.tif")], cwd=root,
                         input="", capture_output=True, text=True, timeout=120, check=False)
    assert bad.returncode == 2 and bad.stderr.startswith("error: ") and "not found" in bad.stderr


def test_route_mean_cost_equals_shared_metric() -> None:
    from lightning_trav.planning.metrics import path_mean_cost

    rng = np.random.default_rng(3)
    cost = np.clip(corridor_costmap() + 0.2 * rng.random(GRID.shape).astype(np.float32), 0, 0.99)
    rp = Replanner(cost, GRID, k=3)
    rp.set_pose(*world(30, 2))
    rp.set_goal(*world(8, 57))
    for r in rp.plan():
        assert r.mean_cost == pytest.approx(path_mean_cost(cost, r.cells), rel=1e-9, abs=1e-9)


# -- metres, not cells: the same 60 m x 40 m ground at 0.5 m, 1 m and 2 m cells -------------------
RESOLUTIONS = [0.5, 1.0, 2.0]
WALL_M = 4.0  # lethal band along the top edge


def ground(res: float) -> tuple[SceneGrid, np.ndarray]:
    """60 m x 40 m at ``res``: a cheap 5 m wide corridor along y = 20 m, a 4 m lethal wall at the top."""
    grid = SceneGrid(CRS.from_epsg(26910), 500_000.0, 4_900_040.0, res, round(60 / res), round(40 / res))
    _, y = grid.cell_to_world(np.arange(grid.height), 0)
    depth = grid.y0 - y  # metres below the top edge, per row (cell centres)
    c = np.full(grid.shape, 0.5)
    c[np.abs(depth - 20.0) < 2.5, :] = 0.05
    c[depth < WALL_M, :] = 1.0
    return grid, c


def metres_to(grid: SceneGrid, cells: np.ndarray, x: float, y: float) -> np.ndarray:
    """Distance (m) from each cell centre to the point (x, y)."""
    cx, cy = grid.cell_to_world(cells[:, 0], cells[:, 1])
    return np.hypot(np.asarray(cx) - x, np.asarray(cy) - y)


@pytest.mark.parametrize("res", RESOLUTIONS)
def test_obstacle_radius_is_metres(res: float) -> None:
    grid, cost = ground(res)
    rp = Replanner(cost, grid, k=1, spacing_m=5.0)
    x0, y_mid = grid.x0, grid.y0 - 20.0
    rp.set_pose(x0 + 1.0, y_mid)
    rp.set_goal(x0 + 57.0, y_mid)
    before = rp.plan()[0]
    assert before.length_m == pytest.approx(56.0, abs=res)  # straight along the corridor, in metres
    ox, oy = x0 + 30.0, y_mid
    rp.add_obstacle(ox, oy, radius=4.0)
    rr, cc = np.mgrid[: grid.height, : grid.width]
    d = metres_to(grid, np.stack([rr.ravel(), cc.ravel()], 1), ox, oy).reshape(grid.shape)
    hit = rp.cost >= 1.0
    inside = d <= 4.0
    assert hit[inside].all()  # every cell centre within 4 m is lethal ...
    # ... and none further than the radius plus a cell diagonal (the disk is centred on the
    # obstacle's cell, which holds any cell it touches)
    assert not (hit & ~(rp.base >= 1.0))[d > 4.0 + res * np.sqrt(2.0) + 1e-9].any()
    after = rp.plan()[0]
    assert metres_to(grid, after.cells, ox, oy).min() > 4.0  # the route keeps 4 m off the centre
    assert after.length_m > before.length_m
    assert tuple(after.cells[0]) == tuple(before.cells[0]) and tuple(after.cells[-1]) == tuple(before.cells[-1])


@pytest.mark.parametrize("res", RESOLUTIONS)
def test_snap_radius_is_metres(res: float) -> None:
    grid, cost = ground(res)
    rp = Replanner(cost, grid, k=1, snap_radius_m=2.5)
    rp.set_goal(grid.x0 + 50.0, grid.y0 - 20.0)
    n_wall = round(WALL_M / res)
    col = round(10.0 / res)
    for row in range(n_wall):  # every wall row: snapped to the first free row iff it lies within 2.5 m
        rp.set_pose_cell((row, col))
        if (n_wall - row) * res <= 2.5:
            assert tuple(rp.plan()[0].cells[0]) == (n_wall, col), (res, row)
        else:
            with pytest.raises(InputError, match="pose on lethal terrain"):
                rp.plan()


@pytest.mark.parametrize("res", RESOLUTIONS)
def test_waypoint_spacing_is_metres(res: float) -> None:
    grid, cost = ground(res)
    rp = Replanner(cost, grid, k=2, spacing_m=5.0)
    rp.set_pose(grid.x0 + 2.0, grid.y0 - 30.0)
    rp.set_goal(grid.x0 + 55.0, grid.y0 - 8.0)
    for r in rp.plan():
        wp = r.waypoints
        gaps = np.hypot(np.diff(wp.easting), np.diff(wp.northing))
        assert np.allclose(gaps[:-1], 5.0, atol=1e-6) and 0 < gaps[-1] <= 5.0 + 1e-6
        assert gaps.sum() == pytest.approx(r.length_m, rel=0.1)  # chords of the same route, in metres
        x, y = grid.cell_to_world(*r.cells[0])
        assert (wp.easting[0], wp.northing[0]) == pytest.approx((float(x), float(y)))


@pytest.mark.parametrize(("mode", "alt_cells"), [("distinct", DEFAULTS.alt_cells), ("distinct", 600), ("exact", 600)])
def test_warm_up_leaves_the_planner_as_it_was(mode: str, alt_cells: int) -> None:
    # The ROS 2 node warms up before its first goal: the planner's costmap, pose, goal, obstacles
    # and cached field are untouched, and the routes are those of a planner that never warmed up
    # (alt_cells 600: this map's alternatives are pooled, and so are the warm-up's).
    rp, cold = (Replanner(corridor_costmap(), GRID, k=2, spacing_m=5.0, mode=mode, alt_cells=alt_cells)
                for _ in range(2))
    for p in (rp, cold):
        p.set_pose(*world(20, 2))
        p.set_goal(*world(20, 57))
        p.add_obstacle(*world(20, 30), radius=4.0)
    cost, obstacles = rp.cost.copy(), list(rp.obstacles)
    assert rp.warm_up() > 0
    assert np.array_equal(rp.cost, cost) and rp.obstacles == obstacles and rp.pose == cold.pose
    assert (rp.cache.hits, rp.cache.misses, rp.cache.repairs) == (0, 0, 0)
    got, ref = rp.plan(), cold.plan()
    assert [r.cost for r in got] == [r.cost for r in ref]
    assert all(np.array_equal(a.cells, b.cells) for a, b in zip(got, ref))
