"""Where a costmap loses: error per class of cells against the truth, and per query against a reference."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from lightning_trav.benchmark import per_class as pc
from lightning_trav.geo.grid import SceneGrid
from lightning_trav.synth.classes import CLASSES, scene_classes


def test_class_errors_sum_over_scenes_cell_weighted() -> None:
    truth = np.array([[0.1, 0.2], [0.5, 1.0]], np.float32)
    a = {"a": np.array([[True, True], [False, False]]), "b": np.array([[False, False], [True, True]])}
    e = pc.ClassErrors()
    e.add({"m": np.array([[0.3, 0.2], [0.4, np.nan]], np.float32)}, truth, a)
    e.add({"m": np.full((2, 2), 0.9, np.float32)}, truth, {"a": np.zeros((2, 2), bool), "b": a["a"]})
    got = {r["class"]: r for r in e.records()}
    # a: scene 1's two cells: cost 0.3, 0.2 vs truth 0.1, 0.2
    assert got["a"]["n_cells"] == 2 and got["a"]["mean"] == pytest.approx(0.25)
    assert got["a"]["bias"] == pytest.approx(0.1) and got["a"]["mae"] == pytest.approx(0.1)
    # b: scene 1's finite cell (0.4 vs 0.5) and scene 2's two (0.9 vs 0.1, 0.2)
    assert got["b"]["n_cells"] == 3 and got["b"]["mean"] == pytest.approx((0.4 + 1.8) / 3)
    assert got["b"]["bias"] == pytest.approx((-0.1 + 0.8 + 0.7) / 3) and got["b"]["mae"] == pytest.approx(1.6 / 3)
    assert got["b"]["share"] == pytest.approx(4 / 8)
    assert "| a | 25.0 % | 0.15 | 0.25 (+0.10) | 0.10 |" in pc.class_markdown(e.records())


def test_paired_queries_and_how_often_a_method_is_worse() -> None:
    rows = [{"scene": "s", "trajectory_id": t, "method": m, "status": st, "d_frechet_1_m": d1, "d_frechet_m": dk}
            for t, m, st, d1, dk in [("q1", "L", "ok", 10, 5), ("q1", "G", "ok", 4, 4), ("q2", "L", "ok", 3, 3),
                                     ("q2", "G", "ok", 6, 2), ("q3", "L", "unreachable", "", ""),
                                     ("q3", "G", "ok", 1, 1)]]
    q = pc.paired_queries(rows, "L", "G")
    assert [(x["trajectory_id"], x["delta_1"], x["delta_k"]) for x in q] == [("q1", 6.0, 1.0), ("q2", -3.0, 1.0)]
    s = pc.query_summary(q)
    assert (s["n"], s["worse_1"], s["mean_worse_by_1"], s["mean_delta_1"]) == (2, 1, 6.0, 1.5)
    assert (s["worse_k"], s["mean_worse_by_k"]) == (2, 1.0)


def test_class_shares_along_a_route() -> None:
    grid = SceneGrid("EPSG:32610", 0.0, 10.0, 1.0, 10, 10)
    track = np.zeros((10, 10), bool)
    track[:, :5] = True  # the western half
    line = np.array([[0.5, 5.5], [9.5, 5.5]])  # west to east across row 4
    share = pc.class_shares(line, grid, {"track": track, "other": ~track})
    assert share["track"] == pytest.approx(0.5, abs=0.06) and share["track"] + share["other"] == pytest.approx(1.0)


@pytest.fixture(scope="module")
def tiny_world(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, SceneGrid]:
    """A synthetic world's truth record (a 120 m scene; no files generated) and its truth grid."""
    from lightning_trav.synth.config import SynthConfig
    from lightning_trav.synth.world import scene_grid

    cfg = SynthConfig(n_scenes=1, seed=3, size_m=120.0)
    d = tmp_path_factory.mktemp("truth")
    (d / "world.json").write_text(json.dumps({"config": cfg.to_dict()}))
    return d, scene_grid(cfg, 0, cfg.truth_res)


def test_synthetic_classes_partition_the_scene_and_match_its_true_cost(tiny_world) -> None:
    from lightning_trav.synth.config import SynthConfig
    from lightning_trav.synth.world import build_world

    truth_dir, grid = tiny_world
    masks = scene_classes(truth_dir, "synth000", grid)
    stack = np.stack([masks[c] for c in CLASSES])
    assert (stack.sum(axis=0) == 1).all()  # every cell in exactly one class
    truth = build_world(SynthConfig(n_scenes=1, seed=3, size_m=120.0), 0)["cost"]  # what truth/ holds
    e = pc.ClassErrors()
    e.add({"truth": truth}, truth, masks)
    got = {r["class"]: r for r in e.records()}
    assert all(r["mae"] == 0 for r in got.values() if r["n_cells"])
    # the generator's surfaces: graded tracks < meadow < forest floor; open water lethal
    assert got["track"]["n_cells"] > 0 and got["forest"]["n_cells"] > 0 and got["water"]["n_cells"] > 0
    assert got["track"]["truth_mean"] < 0.3 < got["grass"]["truth_mean"] < 0.6 < got["forest"]["truth_mean"]
    assert got["water"]["truth_mean"] > 0.9 and got["lethal"]["truth_mean"] == 1.0
    assert masks["water_edge"].any() and not (masks["water_edge"] & masks["water"]).any()
    assert math.isclose(sum(masks[f"slope_{a}_{b}"].mean() for a, b in ((0, 5), (5, 10), (10, 20), (20, 30), (30, 90))),
                        1.0)
