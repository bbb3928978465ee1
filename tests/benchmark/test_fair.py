"""The fair benchmark: tuning never reads an evaluated trajectory unless asked, K candidates each.

Every method gets K candidates, d_F@1 is candidate 0's, and what each site's weights were tuned
on is reported.
"""

from __future__ import annotations

import csv
import json
import shutil
from dataclasses import replace

import numpy as np
import pytest

from lightning_trav.benchmark import runner
from lightning_trav.benchmark.cli import cli
from lightning_trav.benchmark.protocol import FILL_PLANNER, evaluate_trajectory, fill_candidates
from lightning_trav.data.scene import load_scene
from lightning_trav.data.training.splits import split_ids
from lightning_trav.geo.grid import SceneGrid
from lightning_trav.geo.polyline import resample_by_arclength
from lightning_trav.planning import PlannerSettings, distinct_alternatives, frechet, plan_routes
from tests.planning.test_alternatives import terrain

FAST = ("--sweep-step", "0.5")  # 21 weightings instead of 126: the tests check what is read, not the optimum


def _record_sweeps(monkeypatch) -> list[tuple[str, str]]:
    """Wrap the sweep so every (scene, trajectory id) it plans on is recorded."""
    seen: list[tuple[str, str]] = []
    real = runner.sweep_weights

    def spy(site, data, *a, **kw):
        seen.extend((d.scene_id, str(t.get("id"))) for d in data for t in d.trajectories)
        return real(site, data, *a, **kw)

    monkeypatch.setattr(runner, "sweep_weights", spy)
    return seen


def _read_csv(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def test_tuning_never_reads_a_test_trajectory(tmp_path, prepared_scenes, monkeypatch):
    seen = _record_sweeps(monkeypatch)
    test_ids = set(split_ids(prepared_scenes)["test"])
    train_ids = set(split_ids(prepared_scenes)["train"])
    out = tmp_path / "res"
    assert cli(["--scenes", str(prepared_scenes), "--out", str(out), "--no-progress", "--no-figures", *FAST,
                "--methods", "geometric", "uniform", "--tune-max-trajectories", "0"]) == 0
    assert seen and {s for s, _ in seen} == train_ids and not {s for s, _ in seen} & test_ids
    doc = json.loads((out / "table.json").read_text())
    # the tiny scenes carry no site: each is its own, so the test site is tuned on every train scene
    (w,) = doc["geometric_weights"].values()
    assert w["tuned_on_kind"] == runner.TUNED_GLOBAL and set(w["tuned_on"]) == train_ids
    assert "global: train split of every site" in (out / "table.md").read_text()
    # only the explicit flag reads them, and its row is labelled optimistic
    seen.clear()
    argv = ["--scenes", str(prepared_scenes), "--out", str(tmp_path / "res2"), "--no-progress", "--no-figures", *FAST]
    assert cli([*argv, "--methods", "geometric", "uniform", "--tune-in-sample"]) == 0
    assert {s for s, _ in seen} & test_ids
    doc = json.loads((tmp_path / "res2" / "table.json").read_text())
    kinds = {m["method"]: m["kind"] for m in doc["methods"]}
    assert kinds["geometric_insample"] == "optimistic" and doc["best_baseline"] == "geometric"
    (w_in,) = doc["geometric_insample_weights"].values()
    assert w_in["tuned_on_kind"].startswith("in-sample") and set(w_in["tuned_on"]) <= test_ids
    assert "geometric_insample (optimistic)" in (tmp_path / "res2" / "table.md").read_text()


def test_poisoned_test_trajectories_change_nothing(tmp_path, prepared_scenes):
    """Out-of-sample weights do not move when the test drives are replaced by nonsense."""
    root = tmp_path / "scenes"
    shutil.copytree(prepared_scenes, root)
    (test_id,) = split_ids(root)["test"]
    gj_path = root / test_id / "trajectories.geojson"
    args = ["--scenes", str(root), "--no-progress", "--no-figures", *FAST, *FAST, "--methods", "geometric"]
    assert cli([*args, "--out", str(tmp_path / "a")]) == 0
    gj = json.loads(gj_path.read_text())
    for f in gj["features"]:  # a drive straight along the scene's diagonal, nothing like the road
        c = np.asarray(f["geometry"]["coordinates"])
        f["geometry"]["coordinates"] = np.linspace(c.min(axis=0), c.max(axis=0), len(c)).tolist()
    gj_path.write_text(json.dumps(gj))
    assert cli([*args, "--out", str(tmp_path / "b")]) == 0
    wa, wb = (json.loads((tmp_path / x / "table.json").read_text())["geometric_weights"] for x in "ab")
    assert wa == wb


def test_a_site_with_training_scenes_is_tuned_on_them(tmp_path, prepared_scenes, monkeypatch):
    root = tmp_path / "scenes"
    shutil.copytree(prepared_scenes, root)
    idx = json.loads((root / "index.json").read_text())
    for e in idx["scenes"]:
        e["site"] = "valley"
    (root / "index.json").write_text(json.dumps(idx))
    for e in idx["scenes"]:  # the benchmark reads a scene's site from its meta.json
        meta = json.loads((root / e["path"] / "meta.json").read_text())
        (root / e["path"] / "meta.json").write_text(json.dumps({**meta, "site": "valley"}))
    seen = _record_sweeps(monkeypatch)
    splits = split_ids(root)
    assert cli(["--scenes", str(root), "--out", str(tmp_path / "res"), "--no-progress", "--no-figures", *FAST,
                "--methods", "geometric"]) == 0
    w = json.loads((tmp_path / "res" / "table.json").read_text())["geometric_weights"]
    assert list(w) == ["valley"] and w["valley"]["tuned_on_kind"] == runner.TUNED_SITE
    assert {s for s, _ in seen} == set(splits["train"])


def test_every_method_gets_k_candidates_and_d_f1_is_candidate_0(tmp_path, prepared_scenes):
    out = tmp_path / "res"
    assert cli(["--scenes", str(prepared_scenes), "--out", str(out), "--no-progress", "--no-figures", *FAST,
                "--methods", "geometric", "height", "uniform", "--k", "4"]) == 0
    rows = _read_csv(out / "rows.csv")
    assert rows and all(int(r["n_candidates"]) == 4 for r in rows if r["status"] == "ok")
    assert any(int(r["n_distinct"]) < 4 for r in rows)  # the fill did happen somewhere
    by = {(r["trajectory_id"], r["method"]): r for r in rows}
    for path in (out / "routes").glob("*_utm.geojson"):  # scene CRS, metres (the other is lon/lat)
        gj = json.loads(path.read_text())
        driven = {f["properties"]["trajectory_id"]: np.asarray(f["geometry"]["coordinates"])
                  for f in gj["features"] if f["properties"]["role"] == "driven"}
        first = [f for f in gj["features"] if f["properties"]["role"] == "candidate"
                 and f["properties"]["candidate_index"] == 0]
        assert first
        for f in first:
            p = f["properties"]
            d = frechet(resample_by_arclength(np.asarray(f["geometry"]["coordinates"]), 1.0),
                        resample_by_arclength(driven[p["trajectory_id"]], 1.0))
            row = by[(p["trajectory_id"], p["method"])]
            assert float(row["d_frechet_1_m"]) == pytest.approx(d, rel=1e-6, abs=1e-9)
            assert float(row["d_frechet_1_m"]) >= float(row["d_frechet_m"]) - 1e-9
    summary = {s["method"]: s for s in _read_csv(out / "table.csv")}
    assert all(float(s["n_candidates_mean"]) == 4.0 for s in summary.values())
    md = (out / "table.md").read_text()
    assert "d_F@1 (m)" in md and "d_F@K (m)" in md and "win@1" in md and "p@1" in md


def test_fill_gives_k_routes_where_the_distinct_planner_finds_one():
    """A 3-cell corridor between lethal walls: one distinct route, filled to K cheapest-first."""
    cost = np.ones((20, 40), np.float32)
    cost[9:12, :] = 0.1
    grid = SceneGrid("EPSG:26910", 0.0, 20.0, 1.0, 40, 20)
    xy = np.array([[0.5, 10.5], [39.5, 10.5]])
    settings = PlannerSettings(k=4, snap_radius_m=1.0)
    assert len(plan_routes(cost, (10, 0), (10, 39), k=4)) == 1
    r = evaluate_trajectory(cost, grid, {"id": "t", "xy": xy}, settings)
    assert r.ok and r.n_distinct == 1 and r.n_candidates == 4 == len({c.tobytes() for c in r.candidates})
    costs = r.candidate_plan_cost
    assert costs[0] == min(costs) and costs[1:] == sorted(costs[1:])
    assert r.d_frechet_1_m == r.candidate_d_frechet_m[0] and r.d_frechet_m == min(r.candidate_d_frechet_m)


def test_the_fill_is_never_pooled():
    """Detours a few cells apart are finer than a block: the fill plans them unpooled on any map."""
    cost = terrain(90, seed=0)
    start, goal = (3, 3), (86, 86)
    cost[start] = cost[goal] = 0.2
    best = plan_routes(cost, start, goal, k=1)
    settings = PlannerSettings(k=4)
    filled = fill_candidates(cost, start, goal, best, settings)
    assert len(filled) == 4
    pooled = fill_candidates(cost, start, goal, best, replace(settings, alt_cells=400))
    assert [p.cells.tobytes() for p in pooled] == [p.cells.tobytes() for p in filled]
    # What pooling would have given instead (the test's own check that it makes a difference).
    fill = {**settings.distinct_kw(), **FILL_PLANNER, "alt_cells": 400}
    assert [p.cells.tobytes() for p in distinct_alternatives(cost, start, goal, 5, **fill)[1:4]] != [
        p.cells.tobytes() for p in filled[1:]]


def test_tuning_on_another_scenes_folder(tmp_path, prepared_scenes, monkeypatch):
    """An unseen world benchmarked whole, tuned on the training world's train split.

    A split file puts every scene in test; scene ids repeat across the two folders.
    """
    unseen = tmp_path / "unseen"
    shutil.copytree(prepared_scenes, unseen)
    ids = [e["id"] for e in json.loads((unseen / "index.json").read_text())["scenes"]]
    split = tmp_path / "all_test.json"
    split.write_text(json.dumps({"train": [], "val": [], "test": ids}))
    seen = _record_sweeps(monkeypatch)
    out = tmp_path / "res"
    assert cli(["--scenes", str(unseen), "--split-file", str(split), "--tune-scenes", str(prepared_scenes),
                "--out", str(out), "--no-progress", "--no-figures", *FAST, "--methods", "geometric"]) == 0
    assert {s for s, _ in seen} == set(split_ids(prepared_scenes)["train"])
    doc = json.loads((out / "table.json").read_text())
    assert doc["scenes"] == ids and doc["run"]["tune_scenes"] == str(prepared_scenes)
    # without --tune-scenes the same folder has no training scenes outside the evaluated ones
    assert cli(["--scenes", str(unseen), "--split-file", str(split), "--out", str(tmp_path / "r2"),
                "--no-progress", "--no-figures", *FAST, "--methods", "geometric"]) == 2
    assert not (tmp_path / "r2" / "table.json").exists()
    assert load_scene(unseen / ids[0], with_rgb=False).trajectories  # the folder itself is intact
