"""The hard constraints in the planner's cost: a thin stream is lethal and never crossed, exactly."""

from __future__ import annotations

import argparse
from types import SimpleNamespace

import numpy as np
import pytest
from rasterio.crs import CRS

from lightning_trav import InputError
from lightning_trav.benchmark.protocol import evaluate_trajectory
from lightning_trav.benchmark.runner import Method, planner_cost
from lightning_trav.geo.grid import SceneGrid
from lightning_trav.planning import PlannerSettings, cells_to_world
from lightning_trav.runtime.constraints import (
    NO_CONSTRAINTS,
    Constraints,
    add_constraint_args,
    close_diagonal_gaps,
    constrained_cost,
    constraint_masks,
    constraints_from_args,
)

N = 40
CROSSING = (10, 15)  # where the track (row 10) crosses the stream: a culvert


def _stream_scene() -> SimpleNamespace:
    """Flat valid terrain, a one-cell OSM stream and a mapped track crossing it.

    The stream runs on the diagonal col = row + 5 (an 8-connected line from the top border to
    the right border); the track runs along row 10.
    """
    grid = SceneGrid(CRS.from_epsg(32633), 400_000.0, 5_000_000.0, 1.0, N, N)
    z = np.zeros((N, N), np.float32)
    water = np.zeros((N, N), np.uint8)
    r = np.arange(N - 5)
    water[r, r + 5] = 1
    track = np.zeros((N, N), np.uint8)
    track[10, :] = 1
    rasters = {"height": z + 100.0, "slope": z.copy(), "valid": np.ones((N, N), np.uint8), "osm_water": water,
               "osm_track": track, "osm_road": np.zeros_like(water), "osm_path": np.zeros_like(water),
               "inv_intensity": z + 0.5}
    return SimpleNamespace(grid=grid, rasters=rasters, path="stream_scene")


def _query(scene, start, goal) -> dict:
    return {"id": "q", "xy": cells_to_world(scene.grid, np.asarray([start, goal]))}


def test_one_cell_stream_is_lethal_and_routes_never_cross_it():
    scene = _stream_scene()
    flat = Method("flat", "sanity", lambda s: np.full(s.grid.shape, 0.2, np.float32))
    cost = planner_cost(flat, scene, Constraints())
    stream = scene.rasters["osm_water"] > 0
    closing = np.zeros_like(stream)
    r = np.arange(N - 6)
    closing[r, r + 6] = True  # each diagonal step gets the upper-right cell of its 2x2 block
    on_track = scene.rasters["osm_track"] > 0
    expected = (stream | closing) & ~on_track
    assert int(expected.sum()) == 35 + 34 - 2  # the line, its closing cells, minus the crossing
    np.testing.assert_array_equal(cost >= 1.0, expected)
    np.testing.assert_array_equal(cost[expected], 1.0)
    np.testing.assert_array_equal(cost[~expected], np.float32(0.2))
    # start above-right of the stream, goal below-left: the only way over is the culvert
    q = _query(scene, (2, 30), (30, 2))
    res = evaluate_trajectory(cost, scene.grid, q, PlannerSettings(k=4))
    assert res.ok and res.n_candidates == 4
    lethal = cost >= 1.0
    for cells in res.candidates:
        assert not lethal[cells[:, 0], cells[:, 1]].any()
        a, b = cells[:-1], cells[1:]
        assert not (lethal[a[:, 0], b[:, 1]] & lethal[b[:, 0], a[:, 1]]).any()  # no squeeze between corners
        side = np.sign(cells[:, 1] - cells[:, 0] - 5)
        assert side[0] > 0 and side[-1] < 0
        over = (stream | closing)[cells[:, 0], cells[:, 1]]
        assert over.any() and (cells[over, 0] == CROSSING[0]).all()  # over the water on the culvert only
    # the raw cost's route squeezes diagonally between two stream cells, far from the culvert:
    # what the closing cells stop, even where the stream alone would be lethal
    raw = evaluate_trajectory(planner_cost(flat, scene, NO_CONSTRAINTS), scene.grid, q, PlannerSettings(k=1))
    a, b = raw.candidates[0][:-1], raw.candidates[0][1:]
    squeeze = stream[a[:, 0], b[:, 1]] & stream[b[:, 0], a[:, 1]]
    assert squeeze.any() and not (a[squeeze, 0] == CROSSING[0]).any()


def test_without_the_crossing_the_goal_is_unreachable():
    scene = _stream_scene()
    scene.rasters["osm_track"][:] = 0
    cost = constrained_cost(np.full((N, N), 0.2), scene.rasters)
    res = evaluate_trajectory(cost, scene.grid, _query(scene, (2, 30), (30, 2)), PlannerSettings(k=1))
    assert res.status == "unreachable"
    c = Constraints(water_crossings=False)
    scene.rasters["osm_track"][10, :] = 1
    assert constraint_masks(scene.rasters, c).lethal[CROSSING]


def test_close_diagonal_gaps_adds_one_cell_per_diagonal_step():
    m = np.zeros((4, 4), bool)
    m[0, 0] = m[1, 1] = True  # main diagonal
    m[3, 2] = m[2, 3] = True  # anti-diagonal
    out = close_diagonal_gaps(m)
    assert {tuple(x) for x in np.argwhere(out & ~m)} == {(0, 1), (2, 2)}
    square = np.ones((2, 2), bool)
    np.testing.assert_array_equal(close_diagonal_gaps(square), square)


def test_slope_step_and_no_lidar_policies():
    valid = np.ones((6, 6), np.uint8)
    valid[0, 0] = 0
    h = np.full((6, 6), 10.0)
    h[0, 0] = np.nan
    h[4, 4] = 11.0  # a 1 m block: its own cell and its 8 neighbours see a 1 m step
    slope = np.zeros((6, 6))
    slope[2, 1] = np.radians(40.0)
    r = {"height": h, "slope": slope, "valid": valid}
    m = constraint_masks(r, Constraints(max_slope_deg=30.0, max_step_m=0.5, no_lidar="unknown", terrain="returns"))
    step = np.zeros((6, 6), bool)
    step[3:6, 3:6] = True
    expected = step.copy()
    expected[2, 1] = True
    np.testing.assert_array_equal(m.lethal, expected)
    np.testing.assert_array_equal(m.unknown, valid == 0)
    c = Constraints(max_slope_deg=30.0, no_lidar="unknown", terrain="returns")
    cost = constrained_cost(np.full((6, 6), 0.3), r, c)
    assert np.isnan(cost[0, 0]) and cost[2, 1] == 1.0 and cost.dtype == np.float64
    lethal_holes = constraint_masks(r, Constraints(no_lidar="lethal"))
    assert lethal_holes.lethal[0, 0] and not lethal_holes.unknown.any()
    c = Constraints(max_slope_deg=30.0, max_step_m=None, dilate_cells=1, terrain="returns")
    dil = constraint_masks(r, c).lethal
    assert dil[1, 1] and dil[3, 1] and dil[2, 0] and dil[2, 2] and not dil[1, 0] and int(dil.sum()) == 5


def test_flags_override_the_base_and_off_switches_a_check_off():
    p = argparse.ArgumentParser()
    add_constraint_args(p)
    base = Constraints(max_slope_deg=25.0)
    assert constraints_from_args(p.parse_args([]), base) == base
    c = constraints_from_args(p.parse_args(["--max-slope-deg", "off", "--max-step-m", "0.3", "--no-water",
                                            "--no-lidar", "unknown"]), base)
    assert (c.max_slope_deg, c.max_step_m, c.water, c.no_lidar) == (None, 0.3, False, "unknown")
    assert constraints_from_args(p.parse_args(["--no-constraints"]), base) == NO_CONSTRAINTS
    with pytest.raises(SystemExit):
        p.parse_args(["--max-step-m", "tall"])


def test_stored_thresholds_round_trip_and_bad_ones_are_refused():
    c = Constraints(max_step_m=0.4, dilate_cells=2, no_lidar="lethal")
    assert Constraints.from_dict(c.to_dict()) == c
    assert Constraints.from_dict({}) == Constraints() == Constraints.from_dict(None)
    with pytest.raises(InputError, match="unknown constraint keys"):
        Constraints.from_dict({"max_slop_deg": 3})
    with pytest.raises(InputError, match="no_lidar"):
        Constraints(no_lidar="maybe")
