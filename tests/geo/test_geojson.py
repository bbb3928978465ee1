"""RFC 7946 GeoJSON (lon/lat) with the scene-CRS original in a sibling file."""

from __future__ import annotations

import json

import numpy as np
import pytest
from rasterio.crs import CRS

from lightning_trav.data.scene import load_trajectories
from lightning_trav.geo.crs import from_wgs84
from lightning_trav.geo.geojson import projected_sibling, write_geojson_lonlat

CRS_UTM = 32633


def collection() -> dict:
    line = [[400_000.0, 5_000_000.0], [400_100.5, 5_000_050.25], [400_300.0, 5_000_000.0]]
    ring_a = [[400_000.0, 5_000_000.0], [400_010.0, 5_000_000.0], [400_010.0, 5_000_010.0], [400_000.0, 5_000_000.0]]
    ring_b = [[400_002.0, 5_000_002.0], [400_004.0, 5_000_002.0], [400_002.0, 5_000_004.0], [400_002.0, 5_000_002.0],
              [400_002.0, 5_000_002.0]]
    return {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"id": "t0", "length_m": 300.0, "start": line[0], "goal": line[-1]},
         "geometry": {"type": "LineString", "coordinates": line}},
        {"type": "Feature", "properties": {"id": "p"},
         "geometry": {"type": "Point", "coordinates": [400_050.0, 5_000_020.0, 12.5]}},
        {"type": "Feature", "properties": {"id": "poly"},
         "geometry": {"type": "Polygon", "coordinates": [ring_a, ring_b]}},
    ]}


def test_lonlat_file_and_projected_sibling(tmp_path) -> None:
    gj = collection()
    path, sib = write_geojson_lonlat(tmp_path / "trajectories.geojson", gj, CRS_UTM)
    assert sib == projected_sibling(path) == tmp_path / "trajectories_utm.geojson"
    ll = json.loads(path.read_text())
    assert "crs" not in ll  # RFC 7946: WGS84 lon/lat, no crs member
    proj = json.loads(sib.read_text())
    assert proj["crs"]["properties"]["name"] == "urn:ogc:def:crs:EPSG::32633"
    for f_ll, f_utm in zip(ll["features"], gj["features"]):
        assert f_ll["properties"] == f_utm["properties"]
    lon, lat = np.array(ll["features"][0]["geometry"]["coordinates"]).T
    assert np.all((12 < lon) & (lon < 14) & (45 < lat) & (lat < 46))
    e, n = from_wgs84(CRS_UTM, lon, lat)  # lon first (always_xy), back to metres within 0.1 mm
    assert np.allclose(np.stack([e, n], 1), gj["features"][0]["geometry"]["coordinates"], atol=1e-4)
    pt = ll["features"][1]["geometry"]["coordinates"]
    assert len(pt) == 3 and pt[2] == 12.5  # elevation kept
    rings = ll["features"][2]["geometry"]["coordinates"]
    assert [len(r) for r in rings] == [4, 5] and rings[0][0] == rings[0][-1]


def test_load_trajectories_reads_the_scene_crs_sibling(tmp_path) -> None:
    gj = collection()
    gj["features"] = gj["features"][:1]
    path, _ = write_geojson_lonlat(tmp_path / "trajectories.geojson", gj, CRS_UTM)
    back = load_trajectories(path)
    assert np.array_equal(back[0]["xy"], np.array(gj["features"][0]["geometry"]["coordinates"]))
    projected_sibling(path).unlink()  # an older scene: trajectories.geojson alone, in the scene CRS
    (tmp_path / "trajectories.geojson").write_text(json.dumps(gj))
    assert np.array_equal(load_trajectories(path)[0]["xy"], back[0]["xy"])


def test_a_one_position_route_is_a_point_and_longer_ones_are_linestrings() -> None:
    from lightning_trav.geo.geojson import line_geometry

    assert line_geometry([[1.5, 2.5]]) == {"type": "Point", "coordinates": [1.5, 2.5]}
    assert line_geometry(np.array([[0, 0], [1, 1]])) == {"type": "LineString", "coordinates": [[0.0, 0.0], [1.0, 1.0]]}
    with pytest.raises(ValueError, match="without positions"):
        line_geometry(np.zeros((0, 2)))


def test_benchmark_routes_geojson_writes_a_one_cell_candidate_as_a_point() -> None:
    from lightning_trav.benchmark.protocol import TrajectoryResult
    from lightning_trav.benchmark.report import routes_geojson
    from lightning_trav.geo.grid import SceneGrid

    grid = SceneGrid(crs=CRS.from_epsg(32610), x0=500000.0, y0=4100000.0, res=1.0, width=8, height=8)
    row = TrajectoryResult(scene="s", trajectory_id="t0", method="m", status="ok",
                           candidates=[np.array([[3, 3]]), np.array([[1, 1], [2, 2]])], chosen_index=0,
                           candidate_d_frechet_m=[1.0, 2.0], candidate_plan_cost=[0.0, 1.0])
    fc = routes_geojson("s", grid, [{"id": "t0", "xy": [[500000.5, 4099999.5], [500001.5, 4099998.5]]}], [row])
    kinds = [f["geometry"]["type"] for f in fc["features"]]
    assert kinds == ["LineString", "Point", "LineString"]
