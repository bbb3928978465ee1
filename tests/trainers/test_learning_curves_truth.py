"""Learning curves that matter: d_F@K and the s.e. beside d_F@1, agreement with a known true cost, the row at init."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from lightning_trav.geo.raster_io import write_geotiff
from lightning_trav.route_validation import METRIC, METRIC_K, METRIC_SE, RouteScores, score_routes, select_routes
from lightning_trav.runtime.constraints import Constraints
from tests.helpers.scenes import make_prepared_scene

# every evidence check off: the planner's cost is exactly 1 - T, so the agreement is known in closed form
NO_CONSTRAINTS = Constraints(water=False, water_evidence_min=None, max_slope_deg=None, max_step_m=None)


def test_standard_error_is_the_sample_sd_over_root_n() -> None:
    s = RouteScores(d_frechet_m=[1.0, 2.0, 3.0, 4.0])
    assert s.se == pytest.approx(math.sqrt(5.0 / 3.0) / 2.0, rel=1e-12)  # sd (ddof 1) sqrt(5/3), n = 4
    assert math.isnan(RouteScores(d_frechet_m=[3.0]).se)


def _synth_like_scene(root: Path, sid: str, index: int) -> Path:
    """A prepared scene whose meta.json names raw inputs in a synth layout (raw/pointcloud/<sid>.laz)."""
    d = make_prepared_scene(root / "scenes", sid, index, size=48, n_traj=2)
    meta = json.loads((d / "meta.json").read_text())
    meta["sources"] = {"lidar": str(root / "raw" / "pointcloud" / f"{sid}.laz")}
    (d / "meta.json").write_text(json.dumps(meta))
    return d


def test_truth_agreement_is_spearman_on_passable_cells_and_mean_cost_on_lethal(tmp_path: Path) -> None:
    from lightning_trav.data.scene import load_scene

    with_truth, without = _synth_like_scene(tmp_path, "s00", 0), _synth_like_scene(tmp_path, "s01", 1)
    grid = load_scene(with_truth, with_rgb=False).grid
    h, w = grid.shape
    n_lethal = 4 * w
    n = h * w - n_lethal
    truth = np.ones((h, w), np.float32)  # the top 4 rows lethal
    truth.flat[n_lethal:] = (np.arange(n) + 1.0) / (n + 2.0)  # distinct: ranks 0 .. n-1
    write_geotiff(tmp_path / "raw" / "truth" / "s00_cost.tif", truth, grid)
    cost = truth.copy()
    cost[:4] = 0.25  # what the map costs on the lethal cells
    a, b = n_lethal + 10, n_lethal + 11
    cost.flat[a], cost.flat[b] = truth.flat[b], truth.flat[a]  # two neighbouring ranks swapped: d = +-1
    routes = select_routes([with_truth, without], 8)
    scores = score_routes(lambda s: (1.0 - cost).astype(np.float32), routes, NO_CONSTRAINTS, truth="auto")
    assert list(scores.truth) == ["s00"]  # s01 has no truth beside its raw inputs
    # Spearman without ties: 1 - 6 sum d^2 / (n (n^2 - 1))
    assert scores.truth["s00"]["spearman"] == pytest.approx(1.0 - 12.0 / (n * (n * n - 1.0)), abs=1e-9)
    assert scores.truth["s00"]["cost_on_lethal"] == pytest.approx(0.25, abs=1e-6)
    assert scores.truth_mean("spearman") == scores.truth["s00"]["spearman"]
    # d_F@K is the closest of K candidates, candidate 0 among them: never above d_F@1
    assert len(scores.d_frechet_k_m) == len(scores.d_frechet_m) == len(routes)
    assert all(k <= one + 1e-9 for k, one in zip(scores.d_frechet_k_m, scores.d_frechet_m))
    pattern = str(tmp_path / "raw" / "truth" / "{scene}_cost.tif")
    assert list(score_routes(lambda s: 1.0 - cost, routes, NO_CONSTRAINTS, truth=pattern).truth) == ["s00"]
    assert score_routes(lambda s: 1.0 - cost, routes, NO_CONSTRAINTS, truth=None).truth == {}


def test_fit_learning_curves_start_with_a_row_at_initialisation(trained: dict) -> None:
    import csv

    from lightning_trav.learning_curves import read_rows

    rows = read_rows(trained["dir"] / "ckpt" / "learning_curves.csv")
    assert [(r["epoch"], r["step"]) for r in rows][:2] == [(-1.0, 0.0), (0.0, rows[1]["step"])]
    assert rows[1]["step"] > 0
    for key in (METRIC, METRIC_K, METRIC_SE, "val_loss", "val_loss_path"):
        assert key in rows[0] and key in rows[1], key
    assert rows[0][METRIC_K] <= rows[0][METRIC] + 1e-9
    # the row at init is not a logged (monitored) value: the logger and the checkpoint see epoch 0 only
    logged = [r[METRIC] for r in csv.DictReader(trained["metrics"].open()) if r.get(METRIC)]
    assert len(logged) == 1 and float(logged[0]) == pytest.approx(rows[1][METRIC], rel=1e-5)
