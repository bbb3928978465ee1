"""The T-to-cost calibration: its cost map, its record, the tuner on drives whose answer is known, the benchmark."""

from __future__ import annotations

import json

import numpy as np
import pytest
from rasterio.crs import CRS
from scipy.ndimage import gaussian_filter

from lightning_trav import InputError
from lightning_trav.benchmark.baselines import SiteTrajectories
from lightning_trav.benchmark.calibrate import calibration_grid, tune_calibration
from lightning_trav.geo.grid import SceneGrid
from lightning_trav.planning import DEFAULTS, PlannerSettings
from lightning_trav.runtime.calibration import IDENTITY, Calibration
from lightning_trav.runtime.constraints import cost_from_traversability
from tests.helpers.drives import optimal_drives

T = np.array([[0.0, 1e-8, 0.25], [0.5, 0.9, 1.0]], np.float32)


def test_no_calibration_is_one_minus_t() -> None:
    want = np.clip(1.0 - T.astype(np.float64), 0.0, 1.0)
    for cal in (None, IDENTITY, Calibration.from_dict(None), Calibration.from_dict({})):
        got = cost_from_traversability(T, cal)
        assert got.dtype == np.float64
        np.testing.assert_array_equal(got, want)
    assert Calibration.from_dict({}) is IDENTITY and IDENTITY.is_identity and IDENTITY.to_dict() == {}
    assert IDENTITY.planner_length_weight(0.05) == 0.05 and IDENTITY.planner_length_weight(0.05, 0.3) == 0.3


def test_gamma_shapes_the_cost_and_keeps_it_below_lethal() -> None:
    cal = Calibration(gamma=2.0, length_weight=0.2)
    got = cost_from_traversability(T, cal)
    np.testing.assert_allclose(got, np.clip(1.0 - T.astype(np.float64), 0, 1) ** 2, rtol=0, atol=1e-15)
    assert got[0, 1] < 1.0  # T = 1e-8: still below lethal after the power
    assert cost_from_traversability(T, Calibration(gamma=0.5))[0, 1] < 1.0
    assert got.min() >= 0.0 and got.max() <= 1.0
    # the length weight is the calibration's unless a flag gives one
    assert cal.planner_length_weight(0.05) == 0.2 and cal.planner_length_weight(0.05, 0.01) == 0.01
    assert cal.settings(PlannerSettings()).length_weight == 0.2


def test_the_record_round_trips_and_refuses_bad_values() -> None:
    cal = Calibration(gamma=1.5, length_weight=0.1, tuned_on="x split train", n_trajectories=9,
                      mean_d_frechet_m=3.0, identity_d_frechet_m=4.0)
    assert Calibration.from_dict(json.loads(json.dumps(cal.to_dict()))) == cal
    with pytest.raises(InputError, match="unknown calibration keys"):
        Calibration.from_dict({"gamma": 2.0, "offset": 0.1}, "m.onnx")
    for bad in ({"gamma": 0.0}, {"gamma": float("nan")}, {"length_weight": -1.0}, {"gamma": "2"}):
        with pytest.raises(InputError, match="m.onnx: calibration"):
            Calibration.from_dict(bad, "m.onnx")


def test_the_grid_starts_with_the_identity() -> None:
    grid = calibration_grid((0.5, 1.0), (0.1, 0.05), 0.05)
    assert grid[0] == (1.0, 0.05) and len(grid) == 4 and len(set(grid)) == 4
    assert calibration_grid((2.0,), (0.1,), 0.05)[0] == (1.0, 0.05)  # tried even when not asked for
    with pytest.raises(InputError, match="--gammas"):
        calibration_grid((0.0,), (0.1,), 0.05)
    with pytest.raises(InputError, match="--length-weights"):
        calibration_grid((1.0,), (), 0.05)


def _scene(seed: int, true: Calibration, n_traj: int = 6, size: int = 40) -> SiteTrajectories:
    """A smooth random T; drives = the optimal routes on the cost of the ``true`` calibration."""
    rng = np.random.default_rng(seed)
    f = gaussian_filter(rng.standard_normal((size, size)), 3.0)
    t = ((f - f.min()) / np.ptp(f)).astype(np.float32)
    grid = SceneGrid(CRS.from_epsg(26910), 500_000.0, 4_900_000.0, 1.0, size, size)
    cost = cost_from_traversability(t, true)
    trajs = optimal_drives(cost, grid, n_traj, rng, true.planner_length_weight(DEFAULTS.length_weight))
    return SiteTrajectories(f"s{seed}", t[None], grid, trajs)


@pytest.mark.parametrize("true", [Calibration(gamma=3.0, length_weight=0.02),
                                  Calibration(gamma=0.5, length_weight=0.2)])
def test_the_tuner_recovers_the_calibration_the_drives_were_planned_with(true) -> None:
    data = [_scene(1, true), _scene(2, true, n_traj=3)]
    res = tune_calibration(data, PlannerSettings(), gammas=(0.5, 1.0, 3.0), length_weights=(0.02, 0.05, 0.2),
                           tuned_on="constructed")
    assert res.n_trajectories == 9 and len(res.grid) == 9 and res.grid[0] == (1.0, 0.05)
    cal = res.calibration
    assert (cal.gamma, cal.length_weight) == (true.gamma, true.length_weight)
    assert cal.mean_d_frechet_m == pytest.approx(0.0, abs=1e-9)  # the drives are its optimal routes
    assert cal.identity_d_frechet_m == pytest.approx(res.scores[0]) and cal.identity_d_frechet_m > 0.5
    assert np.sort(res.scores)[1] > 0.1  # every other candidate plans some drive differently
    assert cal.tuned_on == "constructed" and cal.n_trajectories == 9
    assert "| gamma" in res.table()


def test_a_drive_no_candidate_plans_is_left_out_of_the_means() -> None:
    true = Calibration(gamma=3.0, length_weight=0.02)
    d = _scene(1, true)
    off = np.array([[0.0, 0.0], [1.0, 1.0]])  # far off the grid: no candidate can plan it
    d.trajectories.append({"id": "off", "xy": off})
    res = tune_calibration([d], PlannerSettings(), gammas=(1.0, 3.0), length_weights=(0.02, 0.05))
    assert res.n_unplannable == 1 and res.n_trajectories == 6 and res.calibration.n_trajectories == 6
    assert (res.calibration.gamma, res.calibration.length_weight) == (3.0, 0.02)
    assert res.calibration.mean_d_frechet_m == pytest.approx(0.0, abs=1e-9) and res.scores.max() < 100


def test_drives_planned_on_one_minus_t_keep_the_identity() -> None:
    true = Calibration(length_weight=DEFAULTS.length_weight)
    res = tune_calibration([_scene(3, true)], PlannerSettings(), gammas=(1.0, 2.0), length_weights=(0.05, 0.2))
    assert (res.calibration.gamma, res.calibration.length_weight) == (1.0, 0.05)
    assert res.calibration.mean_d_frechet_m == pytest.approx(0.0, abs=1e-9)


def test_no_drives_is_an_error() -> None:
    empty = SiteTrajectories("s", np.zeros((1, 4, 4), np.float32), None, [])
    with pytest.raises(InputError, match="no goal-directed training drives"):
        tune_calibration([empty], PlannerSettings(), tuned_on="root split train")
