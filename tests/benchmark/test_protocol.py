"""The protocol's metrics on hand-made routes, candidate choice, and bad endpoints."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rasterio.crs import CRS

from lightning_trav.benchmark.protocol import (
    STATUS_OK,
    STATUS_SNAP_FAILED,
    STATUS_UNREACHABLE,
    evaluate_trajectory,
    route_frechet_m,
    route_metrics,
)
from lightning_trav.geo.grid import SceneGrid
from lightning_trav.geo.polyline import resample_by_arclength
from lightning_trav.planning import PlannerSettings, cells_to_world

RES = 2.0  # metres per cell: every distance below is checked in metres, not cells


def _grid(h: int = 11, w: int = 21) -> SceneGrid:
    return SceneGrid(CRS.from_epsg(32633), 400_000.0, 5_000_000.0, RES, w, h)


def _detour() -> np.ndarray:
    """Row 5 to col 5, up to row 0, along row 0 to col 15, down, along row 5 to col 20."""
    cells = [(5, c) for c in range(6)] + [(r, 5) for r in range(4, -1, -1)]
    cells += [(0, c) for c in range(6, 16)] + [(r, 15) for r in range(1, 6)]
    cells += [(5, c) for c in range(16, 21)]
    return np.asarray(cells, np.int64)


def test_straight_drive_against_detour_exact_metrics():
    grid = _grid()
    cost = np.full(grid.shape, 0.1, np.float32)
    cost[5, :] = 0.5
    straight = np.asarray([(5, c) for c in range(21)], np.int64)
    driven_xy = cells_to_world(grid, straight)
    m = route_metrics(cost, grid, _detour(), driven_xy)
    # Farthest the detour gets from the straight drive is 5 cells = 10 m, and a coupling exists
    # that never exceeds it (the straight walker waits at cols 5 and 15).
    assert m["d_frechet_m"] == pytest.approx(5 * RES, abs=1e-9)
    assert m["driven_length_m"] == pytest.approx(20 * RES)
    assert m["planned_length_m"] == pytest.approx(30 * RES)
    assert m["r_dist"] == pytest.approx(1.5)
    # 10 steps on row 5 at 0.5, 2 steps leaving/joining it at 0.3, 18 steps at 0.1 -> 7.4 / 30.
    assert m["driven_mean_cost"] == pytest.approx(0.5)
    assert m["planned_mean_cost"] == pytest.approx(7.4 / 30, rel=1e-6)
    assert m["r_cost"] == pytest.approx(7.4 / 30 / 0.5, rel=1e-6)
    # The same route as the drive: zero distance, unit ratios.
    same = route_metrics(cost, grid, straight, driven_xy)
    assert same["d_frechet_m"] == pytest.approx(0.0, abs=1e-9)
    assert same["r_dist"] == pytest.approx(1.0) and same["r_cost"] == pytest.approx(1.0)


def test_sparse_gps_fixes_do_not_inflate_frechet():
    """A drive logged every 10 cells is the same curve as one logged every cell."""
    grid = _grid()
    straight = np.asarray([(5, c) for c in range(21)], np.int64)
    dense = cells_to_world(grid, straight)
    sparse = dense[::10]
    assert route_frechet_m(grid, straight, sparse) == pytest.approx(0.0, abs=1e-9)
    pts = resample_by_arclength(sparse, RES)
    assert len(pts) == 21 and np.allclose(pts, dense)


def _wall_map(h: int = 60, w: int = 60) -> tuple[SceneGrid, np.ndarray]:
    """Uniform low cost with a lethal wall down col 30, open at rows 8-10 and 49-51."""
    grid = _grid(h, w)
    cost = np.full((h, w), 0.05, np.float32)
    cost[:, 30] = 1.0
    cost[8:11, 30] = 0.05
    cost[49:52, 30] = 0.05
    return grid, cost


def _traj(grid: SceneGrid, cells: list[tuple[int, int]], tid: str = "t") -> dict:
    return {"id": tid, "xy": cells_to_world(grid, np.asarray(cells))}


def test_keeps_the_candidate_closest_to_the_drive():
    grid, cost = _wall_map()
    # The human drove through the lower gap, a little dearer than the upper one.
    drive = [(29, c) for c in range(2, 10)] + [(29 + i, 10 + i) for i in range(1, 22)]
    drive += [(50, c) for c in range(32, 38)] + [(50 - i, 37 + i) for i in range(1, 22)]
    t = _traj(grid, drive)
    r = evaluate_trajectory(cost, grid, t, PlannerSettings(k=4, mode="distinct"), scene="s", method="m")
    assert r.status == STATUS_OK and r.n_candidates >= 2
    assert r.chosen_index == int(np.argmin(r.candidate_d_frechet_m)) != 0  # not the cheapest route
    chosen = r.candidates[r.chosen_index]
    assert not np.any(cost[chosen[:, 0], chosen[:, 1]] >= 1.0)
    assert chosen[:, 0].max() >= 49  # it goes through the lower gap, as the drive did
    assert r.d_frechet_m == pytest.approx(route_frechet_m(grid, chosen, t["xy"]))
    assert r.d_frechet_m < min(d for i, d in enumerate(r.candidate_d_frechet_m) if i != r.chosen_index)
    assert r.planning_time_s > 0


def test_endpoint_on_lethal_cell_is_snapped_within_radius():
    grid, cost = _wall_map()
    t = _traj(grid, [(20, 30), (20, 40), (20, 50)])  # starts inside the wall
    r = evaluate_trajectory(cost, grid, t, PlannerSettings(k=1, mode="exact", snap_radius_m=3.0))
    assert r.status == STATUS_OK
    assert r.start_snap_m == pytest.approx(RES)  # one cell sideways
    assert r.goal_snap_m == 0.0
    start = r.candidates[0][0]
    assert cost[start[0], start[1]] < 1.0 and tuple(start) in {(20, 29), (20, 31)}


def test_endpoint_too_far_from_traversable_is_recorded():
    grid, cost = _wall_map()
    cost[:, 27:34] = 1.0  # a 7-cell wide wall: its middle is 4 cells = 8 m from free ground
    cost[8:11, 27:34] = 0.05
    t = _traj(grid, [(25, 30), (25, 50)])
    r = evaluate_trajectory(cost, grid, t, PlannerSettings(k=1, mode="exact", snap_radius_m=6.0))
    assert r.status == STATUS_SNAP_FAILED and "start" in r.error
    assert math.isnan(r.d_frechet_m) and r.chosen_index == -1
    ok = evaluate_trajectory(cost, grid, t, PlannerSettings(k=1, mode="exact", snap_radius_m=8.0))
    assert ok.status == STATUS_OK and ok.start_snap_m == pytest.approx(8.0)


def test_endpoint_off_the_map():
    grid, cost = _wall_map()
    x, y = grid.cell_to_world(20, 0)
    rest = cells_to_world(grid, np.array([(20, 5), (20, 10)]))
    near = {"id": "near", "xy": np.vstack([[x - 3 * RES, y], rest])}
    r = evaluate_trajectory(cost, grid, near, PlannerSettings(k=1, mode="exact", snap_radius_m=4 * RES))
    assert r.status == STATUS_OK and r.start_snap_m == pytest.approx(3 * RES)
    far = {"id": "far", "xy": np.vstack([[x - 50 * RES, y], rest])}
    r = evaluate_trajectory(cost, grid, far, PlannerSettings(k=1, mode="exact", snap_radius_m=4 * RES))
    assert r.status == STATUS_SNAP_FAILED and "outside the map" in r.error


def test_unreachable_goal_is_a_status_not_a_crash():
    grid, cost = _wall_map()
    cost[:, 30] = 1.0  # wall closed
    t = _traj(grid, [(20, 5), (20, 50)], "closed")
    r = evaluate_trajectory(cost, grid, t, PlannerSettings(k=4), scene="s", method="m")
    assert r.status == STATUS_UNREACHABLE and r.chosen_index == -1 and not r.candidates
    assert math.isnan(r.d_frechet_m) and r.error


def test_split_legs():
    from lightning_trav.benchmark.protocol import split_legs

    xy = np.array([[0.0, 0.0], [100.0, 0.0], [100.0, 50.0], [0.0, 50.0]])  # 250 m, a U-turn
    t = {"id": "u", "xy": xy, "length_m": 250.0}
    assert split_legs(t, 0) == [t] and split_legs(t, 400.0) == [t]
    legs = split_legs(t, 100.0)  # 250 / 100 rounds to 2 legs of 125 m
    assert [leg["id"] for leg in legs] == ["u/leg00", "u/leg01"]
    assert np.allclose(legs[0]["xy"][0], [0, 0]) and np.allclose(legs[0]["xy"][-1], [100, 25])
    assert np.allclose(legs[1]["xy"][0], [100, 25]) and np.allclose(legs[1]["xy"][-1], [0, 50])
    for leg in legs:
        assert np.hypot(*np.diff(leg["xy"], axis=0).T).sum() == pytest.approx(125.0)
        assert leg["parent_id"] == "u" and leg["length_m"] == pytest.approx(125.0)
