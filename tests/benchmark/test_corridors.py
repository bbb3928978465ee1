"""Corridor ablation: endpoint groups, Frechet clusters, dense vs sparse traversability."""

from __future__ import annotations

import numpy as np
import pytest
from rasterio.crs import CRS

from lightning_trav.benchmark.corridors import (
    corridor_markdown,
    corridor_rows,
    corridor_summary,
    endpoint_groups,
    find_corridor_pairs,
)
from lightning_trav.geo.grid import SceneGrid

GRID = SceneGrid(CRS.from_epsg(26910), 500_000.0, 4_900_100.0, 1.0, 240, 100)
X0, Y0 = 500_010.0, 4_900_050.0  # A; B is 200 m east


def _trace(rng, tid: str, bulge: float, reverse: bool = False) -> dict:
    s = np.linspace(0, 1, 120)
    x = X0 + 200 * s + rng.normal(0, 0.5, s.size)
    y = Y0 + bulge * np.sin(np.pi * s) + rng.normal(0, 0.5, s.size)
    x[0], y[0], x[-1], y[-1] = X0 + rng.normal(0, 3), Y0 + rng.normal(0, 3), X0 + 200 + rng.normal(0, 3), Y0
    xy = np.stack([x, y], axis=1)
    return {"id": tid, "xy": xy[::-1].copy() if reverse else xy}


@pytest.fixture
def traces():
    rng = np.random.default_rng(0)
    out = [_trace(rng, f"dense{i}", rng.uniform(-2, 2), reverse=(i == 2)) for i in range(4)]
    out.append(_trace(rng, "sparse0", 40.0))
    other = _trace(rng, "other", 0.0)
    other["xy"] = other["xy"][:60]  # ends half way: another endpoint pair
    out.append(other)
    return out


def test_grouping_and_clusters(traces):
    groups = endpoint_groups(traces, 15.0, min_support=2)  # anchors: A and B, not M (one end)
    assert [len(g) for g in groups] == [5]
    # with M an anchor too (the short trace's end, half way), A -> M -> B is A-M plus M-B: the
    # dense traces' A-B sections pass M and leave the A-B group to the sparse trace.
    fine = endpoint_groups(traces, 15.0, min_support=1, through_anchors=True)
    assert sorted(len(g) for g in fine) == [4, 5]
    ab = groups[0]
    assert "other" not in {t["id"] for t in ab}
    # every section runs from A to B, the reversed trace included
    for t in ab:
        assert np.hypot(t["xy"][0][0] - X0, t["xy"][0][1] - Y0) < 30  # within radius of the anchor
        assert np.hypot(t["xy"][-1][0] - X0 - 200, t["xy"][-1][1] - Y0) < 30
    pairs = find_corridor_pairs("s", traces, endpoint_radius_m=15, frechet_threshold_m=12, min_dense=3,
                                min_support=2)
    assert len(pairs) == 1
    p = pairs[0]
    assert sorted(p.dense_ids) == ["dense0", "dense1", "dense2", "dense3"] and p.sparse_ids == ["sparse0"]
    assert p.separation_m > 30
    # too few traces for a dense corridor
    assert find_corridor_pairs("s", traces, min_dense=5) == []
    # a trace chaining another trip after B still contributes its A -> B section
    longer = [dict(t) for t in traces]
    d0 = next(t for t in longer if t["id"] == "dense0")
    d0["xy"] = np.vstack([d0["xy"], d0["xy"][-1] + np.stack([np.zeros(30), -np.linspace(1, 45, 30)], axis=1)])
    chained = find_corridor_pairs("s", longer, endpoint_radius_m=15, frechet_threshold_m=12, min_dense=3,
                                  min_support=2)
    assert any(sorted(p.dense_ids) == ["dense0", "dense1", "dense2", "dense3"] and p.sparse_ids == ["sparse0"]
               for p in chained)
    # one corridor only: no pair
    assert find_corridor_pairs("s", [t for t in traces if t["id"] != "sparse0"]) == []


def test_delta_sign_follows_the_costmap(traces):
    pairs = find_corridor_pairs("s", traces, min_support=2)
    rows_ = np.mgrid[0 : GRID.height, 0 : GRID.width][0]
    yrow, _ = GRID.world_to_cell(X0, Y0)
    near_line = np.abs(rows_ - yrow) <= 4
    good = np.where(near_line, 0.1, 0.6).astype(np.float32)  # cheap along the dense corridor
    bad = np.where(near_line, 0.6, 0.1).astype(np.float32)
    rows = corridor_rows(pairs, "good", good, GRID) + corridor_rows(pairs, "bad", bad, GRID)
    by = {r["method"]: r for r in rows}
    assert by["good"]["t_dense"] > 0.85 and by["good"]["delta"] > 0.3
    assert by["bad"]["delta"] < -0.3
    assert by["good"]["delta"] == pytest.approx(by["good"]["t_dense"] - by["good"]["t_sparse"])
    s = {r["method"]: r for r in corridor_summary(rows)}
    assert s["good"]["share_delta_positive"] == 1.0 and s["bad"]["share_delta_positive"] == 0.0


def test_summary_pairs_methods_against_a_reference():
    """Paired difference over the pairs both methods scored, by hand."""

    def row(method, pair, td, ts):
        return {"method": method, "pair_id": pair, "t_dense": td, "t_sparse": ts, "delta": td - ts}

    rows = [row("A", "p1", 0.8, 0.6), row("A", "p2", 0.7, 0.7), row("A", "p3", 0.9, 0.5),
            row("D", "p1", 0.9, 0.6), row("D", "p2", 0.6, 0.7), row("D", "p4", 0.5, 0.5),
            row("D", "p5", float("nan"), 0.5)]
    s = {r["method"]: r for r in corridor_summary(rows, reference="A")}
    a, d = s["A"], s["D"]
    assert "delta_vs_ref_mean" not in a and a["n_pairs"] == 3
    assert a["delta_mean"] == pytest.approx((0.2 + 0.0 + 0.4) / 3)
    assert a["delta_se"] == pytest.approx(np.std([0.2, 0.0, 0.4]) / np.sqrt(3))
    # D's non-finite pair is dropped; p4 has no A row: the paired mean uses p1 and p2 only
    assert d["n_pairs"] == 3 and d["reference"] == "A"
    diffs = [0.3 - 0.2, -0.1 - 0.0]
    assert d["delta_vs_ref_mean"] == pytest.approx(np.mean(diffs))
    assert d["delta_vs_ref_se"] == pytest.approx(np.std(diffs) / np.sqrt(2))
    assert d["share_beats_ref"] == 0.5
    md = corridor_markdown(list(s.values())).splitlines()
    assert md[2].count("|") == md[3].count("|") == 9
    assert md[4].startswith("| A | 3 |") and md[4].endswith("| ref | - |")
    assert md[5].endswith("| +0.0000 ± 0.0707 | 0.50 |")  # diffs +0.1, -0.1: s.e. 0.1 / sqrt(2)
    assert corridor_markdown([]) == ""
    # without a reference: no paired columns
    plain = corridor_markdown(corridor_summary(rows)).splitlines()
    assert plain[2].count("|") == 7 and "delta_vs_ref_mean" not in corridor_summary(rows)[1]


@pytest.mark.slow
def test_grouping_matches_the_synthetic_truth(tmp_path):
    """On the generated default world, corridor pairs split drivers as the generator did.

    Every corridor pair found at an origin-destination pair of the generator puts that pair's
    dense-route drivers in the dense corridor and its avoiders in the sparse one. The truth
    files are read here only, to check the grouping.
    """
    import json

    from lightning_trav.data.prepare.cli import cli as prepare_cli
    from lightning_trav.data.scene import list_scenes, load_scene
    from lightning_trav.synth.config import SynthConfig
    from lightning_trav.synth.world import generate_world

    generate_world(SynthConfig(n_scenes=4, seed=0), tmp_path / "raw", workers=2, progress=False)
    assert prepare_cli(["--raw", str(tmp_path / "raw"), "--out", str(tmp_path / "scenes"), "--no-progress"]) == 0
    matched, dense, sparse = 0, [], []
    for d in list_scenes(tmp_path / "scenes"):
        scene = load_scene(d, with_rgb=False)
        truth = json.loads((tmp_path / "raw" / "truth" / f"{scene.scene_id}_drivers.json").read_text())
        traces = {t["id"]: t for t in truth["traces"]}
        x0, y0 = truth["truth_grid"]["x0"], truth["truth_grid"]["y0"]

        def base(tid: str, traces=traces) -> dict:  # prepared id "<file stem>:<trace name>[ #k]:<piece>"
            return traces[tid.split(":")[1].split(" ")[0]]

        for p in find_corridor_pairs(scene.scene_id, scene.trajectories, step_m=scene.grid.res):
            a = (np.asarray(p.anchor_a) - (x0, y0)) * (1, -1)  # truth frame: x east, y south
            b = (np.asarray(p.anchor_b) - (x0, y0)) * (1, -1)
            for od in truth["od_pairs"]:
                s, g = np.asarray(od["start"]), np.asarray(od["goal"])
                if min(np.hypot(*(a - s)) + np.hypot(*(b - g)), np.hypot(*(a - g)) + np.hypot(*(b - s))) > 40:
                    continue
                matched += 1
                dense += [base(i)["route"] for i in p.dense_ids if base(i)["od_pair"] == od["id"]]
                sparse += [base(i)["route"] for i in p.sparse_ids if base(i)["od_pair"] == od["id"]]
    # The dense corridor never holds a driver who avoided it; the sparse alternative holds
    # mostly avoiders (a few dense-route drivers stray more than the threshold from the pack).
    assert matched >= 3 and dense and sparse
    assert dense.count("alternative") == 0
    assert sparse.count("alternative") >= 0.75 * len(sparse)
