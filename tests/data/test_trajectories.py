"""Trajectories from kept traces: augmented windows, directness, GeoJSON round trip, the OSM share."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import shapely

from lightning_trav.data.raw.osm import OsmFeatures
from lightning_trav.data.raw.rasterize import polyline_cells
from lightning_trav.data.raw.traces import (
    TraceFilterConfig,
    Trajectory,
    augment_trajectories,
    filter_traces,
    share_outside_osm,
    trace_xy,
    traces_to_trajectories,
    trajectories_geojson,
)
from lightning_trav.data.scene import load_trajectories
from tests.helpers.gps_traces import (
    GRID,
    X0,
    Y0,
    drive,
)


def test_augmented_lengths_and_geometry() -> None:
    long = drive([(X0 + 50, Y0 + 50), (X0 + 1950, Y0 + 50), (X0 + 1950, Y0 + 1950), (X0 + 50, Y0 + 1950)], 8.0)
    mid = drive([(X0 + 100, Y0 + 1000), (X0 + 900, Y0 + 1000)], 8.0, name="mid", seed=3)
    tiny = drive([(X0 + 100, Y0 + 500), (X0 + 250, Y0 + 500)], 8.0, name="tiny")
    kept, _ = filter_traces([long, mid], GRID)
    rng = np.random.default_rng(0)
    trajs = augment_trajectories([*kept, tiny], GRID, rng)
    lengths = np.array([t.length_m for t in trajs])
    assert len(trajs) > 5 and lengths.min() >= 200.0 - 1e-6 and lengths.max() <= 1500.0 + 1e-6
    assert not any(":tiny:" in t.id for t in trajs)  # < 200 m: no trajectory
    assert len({t.id for t in trajs}) == len(trajs)
    whole_mid = next(t for t in trajs if ":mid:" in t.id)
    assert whole_mid.length_m == pytest.approx(kept[1].length_m, rel=0.01)  # <= 1.5 km: kept whole first
    line = shapely.LineString(trace_xy(kept[0], GRID.crs))
    for t in trajs:
        assert t.start == tuple(t.xy[0]) and t.goal == tuple(t.xy[-1])
        if ":drive:" in t.id:
            assert line.hausdorff_distance(shapely.LineString(t.xy)) <= line.length  # sanity
            assert max(line.distance(shapely.Point(p)) for p in t.xy) < 1e-6  # windows lie on the trace
    again = augment_trajectories([*kept, tiny], GRID, np.random.default_rng(0))
    assert [t.id for t in again] == [t.id for t in trajs]
    assert all(np.array_equal(a.xy, b.xy) for a, b in zip(again, trajs))
    with pytest.raises(ValueError):
        augment_trajectories(kept, GRID, rng, min_len_m=500, max_len_m=100)


def test_augmented_windows_are_goal_directed() -> None:
    # a closed square loop of 4 km: whole-loop windows end where they start and are redrawn
    loop = drive([(X0 + 500, Y0 + 500), (X0 + 1500, Y0 + 500), (X0 + 1500, Y0 + 1500),
                   (X0 + 500, Y0 + 1500), (X0 + 500, Y0 + 510)], 8.0, name="loop")
    kept, _ = filter_traces([loop], GRID)
    trajs = augment_trajectories(kept, GRID, np.random.default_rng(0), min_directness=0.5)
    assert trajs, "windows along one or two sides are direct enough"
    for t in trajs:
        straight = float(np.hypot(*(t.xy[-1] - t.xy[0])))
        assert straight / t.length_m >= 0.5 - 1e-9
    # no window of a tight loop qualifies when every window closes on itself
    tight = drive([(X0 + 500, Y0 + 500), (X0 + 600, Y0 + 500), (X0 + 600, Y0 + 600),
                    (X0 + 500, Y0 + 600), (X0 + 500, Y0 + 505)] * 1, 8.0, name="tight")
    kept_t, _ = filter_traces([tight], GRID, TraceFilterConfig(min_length_m=100.0))
    assert augment_trajectories(kept_t, GRID, np.random.default_rng(0), min_len_m=350.0,
                                min_directness=0.5) == []


def test_geojson_round_trip(tmp_path: Path) -> None:
    tr = drive([(X0 + 50, Y0 + 50), (X0 + 1950, Y0 + 1950)], 8.0)
    kept, _ = filter_traces([tr], GRID)
    trajs = augment_trajectories(kept, GRID, np.random.default_rng(1))
    gj = trajectories_geojson(trajs, GRID.crs)
    assert gj["type"] == "FeatureCollection" and "32633" in gj["crs"]["properties"]["name"]
    p = tmp_path / "trajectories.geojson"
    p.write_text(json.dumps(gj))
    back = load_trajectories(p)
    assert len(back) == len(trajs)
    for b, t in zip(back, trajs):
        assert b["id"] == t.id and b["n_points"] == len(t.xy) and b["source"] == t.source
        np.testing.assert_allclose(b["xy"], t.xy, atol=1e-3)
        np.testing.assert_allclose(b["start"], t.start, atol=1e-3)
        assert b["length_m"] == pytest.approx(t.length_m, abs=1e-3)
        assert len(polyline_cells(GRID, b["xy"])[0]) > 0
    whole = traces_to_trajectories(kept, GRID)
    assert len(whole) == len(kept) and whole[0].length_m == pytest.approx(kept[0].length_m, rel=0.005)


def test_share_outside_osm() -> None:
    xy = np.array([[X0, Y0 + 100], [X0 + 1000, Y0 + 100]])
    traj = Trajectory("t", "s", xy, 1000.0, tuple(xy[0]), tuple(xy[-1]))
    road = shapely.LineString([(X0 - 50, Y0 + 103), (X0 + 400, Y0 + 103)])  # 3 m off: inside the buffer
    far = shapely.LineString([(X0 + 600, Y0 + 110), (X0 + 900, Y0 + 110)])  # 10 m off: outside
    river = shapely.LineString([(X0 + 400, Y0 + 100), (X0 + 1000, Y0 + 100)])  # water does not count
    feats = OsmFeatures(GRID.crs, [(road, {"highway": "track"}), (far, {"highway": "path"}),
                                   (river, {"waterway": "river"})])
    share = share_outside_osm([traj], feats)
    # inside: x in [X0, X0 + 400 + 4] (the buffer's round end reaches sqrt(25 - 9) = 4 m further)
    assert share == pytest.approx(1.0 - 404.0 / 1000.0, abs=0.003)
    assert share_outside_osm([{"xy": xy}], OsmFeatures(GRID.crs)) == 1.0
    assert np.isnan(share_outside_osm([], feats))
