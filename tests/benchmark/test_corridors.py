"""Corridor ablation: endpoint groups, Frechet clusters, dense vs sparse traversability."""

from __future__ import annotations

import numpy as np
import pytest
from rasterio.crs import CRS

from lightning_trav.benchmark.corridors import (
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
    groups = endpoint_groups(traces, 15.0)
    assert sorted(len(g) for g in groups) == [1, 5]
    big = max(groups, key=len)
    # the reversed trace is flipped to run like the others
    assert all(np.hypot(*(t["xy"][0] - big[0]["xy"][0])) < 15 for t in big)
    pairs = find_corridor_pairs("s", traces, endpoint_radius_m=15, frechet_threshold_m=12, min_dense=3)
    assert len(pairs) == 1
    p = pairs[0]
    assert sorted(p.dense_ids) == ["dense0", "dense1", "dense2", "dense3"] and p.sparse_ids == ["sparse0"]
    assert p.separation_m > 30
    # too few traces for a dense corridor
    assert find_corridor_pairs("s", traces, min_dense=5) == []
    # one corridor only: no pair
    assert find_corridor_pairs("s", [t for t in traces if t["id"] != "sparse0"]) == []


def test_delta_sign_follows_the_costmap(traces):
    pairs = find_corridor_pairs("s", traces)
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
