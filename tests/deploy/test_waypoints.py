"""Waypoints: UTM <-> WGS84 round trip, spacing, writers."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from lightning_trav_deploy.waypoints import (
    elevation_at,
    route_waypoints,
    utm_crs_of,
    write_gpx,
    write_routes_geojson,
    write_waypoints_csv,
)
from lxml import etree
from rasterio.crs import CRS

from lightning_trav.geo.crs import from_wgs84, to_wgs84, transformer
from lightning_trav.geo.grid import SceneGrid
from lightning_trav.geo.polyline import resample_by_chord


def test_utm_wgs84_round_trip_under_1mm() -> None:
    rng = np.random.default_rng(0)
    for epsg, e0 in ((26910, 500_000.0), (32633, 400_000.0), (32755, 600_000.0)):
        e = e0 + rng.uniform(-50_000, 50_000, 500)
        n = (4_900_000.0 if epsg != 32755 else 6_000_000.0) + rng.uniform(-50_000, 50_000, 500)
        lon, lat = to_wgs84(epsg, e, n)
        e2, n2 = from_wgs84(epsg, lon, lat)
        assert np.max(np.hypot(e2 - e, n2 - n)) < 1e-3


def test_resample_spacing_exact_and_endpoints_kept() -> None:
    xy = np.array([[0.0, 0.0], [30.0, 0.0], [30.0, 25.0]])  # 55 m, one corner
    pts = resample_by_chord(xy, 10.0)
    assert np.allclose(pts[0], xy[0]) and np.allclose(pts[-1], xy[-1])
    assert np.allclose(pts[1:4], [[10, 0], [20, 0], [30, 0]])
    # after the corner: the point on the second leg 10 m (straight line) from (30, 0)
    assert np.allclose(pts[4], [30.0, 10.0]) and np.allclose(pts[5], [30.0, 20.0])
    gaps = np.hypot(*np.diff(pts, axis=0).T)
    assert len(pts) == 7 and np.allclose(gaps[:-1], 10.0) and 0 < gaps[-1] <= 10.0
    # a staircase (8-connected grid route): chords, not arc length, are the spacing
    stair = np.cumsum(np.tile([[1.0, 0.0], [1.0, 1.0]], (40, 1)), axis=0)
    g = np.hypot(*np.diff(resample_by_chord(stair, 3.0), axis=0).T)
    assert np.allclose(g[:-1], 3.0) and g[-1] <= 3.0
    # duplicate points and a zero-length route do not break it
    assert len(resample_by_chord(np.array([[0.0, 0], [0, 0], [0, 5.0]]), 2.0)) == 4
    assert len(resample_by_chord(np.array([[1.0, 1.0], [1.0, 1.0]]), 2.0)) == 2


def test_route_waypoints_spacing_in_metres_on_a_feet_grid() -> None:
    # Oregon Lambert in international feet (the Autzen CRS family): spacing is still metres in UTM.
    crs = CRS.from_epsg(2992)
    grid = SceneGrid(crs, 636_000.0, 849_000.0, 3.28084, 200, 200)  # ~1 m cells in feet
    cells = np.stack([np.arange(0, 150), np.full(150, 20)], axis=1)  # 149 cells south ~ 149 m
    wp = route_waypoints(cells, grid, 10.0, cost=np.zeros(grid.shape))  # nothing blocked: nothing added
    assert utm_crs_of(grid).to_epsg() == 26910
    gaps = np.hypot(np.diff(wp.easting), np.diff(wp.northing))
    assert np.allclose(gaps[:-1], 10.0, atol=1e-6) and gaps[-1] <= 10.0 + 1e-6
    assert 140 < gaps.sum() < 160
    assert wp.zone == "10N"


def test_writers(tmp_path) -> None:
    grid = SceneGrid(CRS.from_epsg(26910), 500_000.0, 4_900_000.0, 1.0, 64, 64)
    cells = np.stack([np.arange(10, 40), np.arange(5, 35)], axis=1)
    wp = route_waypoints(cells, grid, 7.0, cost=None)
    write_waypoints_csv(tmp_path / "r.csv", wp)
    rows = list(csv.DictReader((tmp_path / "r.csv").read_text().splitlines()))
    assert len(rows) == len(wp) and rows[0]["epsg"] == "26910" and rows[0]["utm_zone"] == "10N"
    assert float(rows[1]["easting"]) == wp.easting[1]  # full precision: exact float round trip
    wp2 = route_waypoints(cells[::-1], grid, 5.0, cost=None)
    height = np.arange(64 * 64, dtype=np.float32).reshape(64, 64)
    height[:, :12] = np.nan  # no LiDAR: no <ele>
    ele = [elevation_at(w, grid, height) for w in (wp, wp2)]
    write_gpx(tmp_path / "r.gpx", [wp, wp2], ["best", "alt"], elevations=ele)
    ns = {"g": "http://www.topografix.com/GPX/1/1"}
    rtes = etree.parse(str(tmp_path / "r.gpx")).findall(".//g:rte", ns)
    assert [r.find("g:name", ns).text for r in rtes] == ["best", "alt"]
    for rte, w, el in zip(rtes, (wp, wp2), ele):
        pts = rte.findall("g:rtept", ns)
        assert len(pts) == len(w) and abs(float(pts[0].get("lat")) - w.lat[0]) < 1e-8
        got = [p.find("g:ele", ns) for p in pts]
        assert [g is None for g in got] == list(np.isnan(el))
        assert all(float(g.text) == pytest.approx(e, abs=1e-3) for g, e in zip(got, el) if g is not None)
    r0, c0 = grid.world_to_cell(*transformer(wp.utm_crs, grid.crs).transform(wp.easting[3], wp.northing[3]))
    assert ele[0][3] == height[r0, c0] and np.isnan(ele[0][0])  # cells[0] is in column 5: no LiDAR
    write_routes_geojson(tmp_path / "r.geojson", [{"rank": 0, "lonlat": np.stack([wp.lon, wp.lat], 1)}], wp)
    gj = json.loads((tmp_path / "r.geojson").read_text())
    assert gj["features"][0]["geometry"]["type"] == "LineString"
    lon, lat = gj["features"][0]["geometry"]["coordinates"][0]
    assert -124 < lon < -122 and 44 < lat < 45  # lon/lat order (RFC 7946)
