"""Start and goal in one cell: onboard writes a route of one waypoint, valid GeoJSON (a Point), GPX and CSV."""

from __future__ import annotations

import csv
import json

import numpy as np
from lightning_trav_deploy.onboard import cli as onboard_cli
from lxml import etree

from lightning_trav.geo.crs import from_wgs84
from lightning_trav.geo.grid import SceneGrid


def valid_geojson_geometries(gj: dict) -> None:
    """RFC 7946 3.1: a LineString has >= 2 positions, a Point one position of 2 numbers."""
    for f in gj["features"]:
        g = f["geometry"]
        if g["type"] == "LineString":
            assert len(g["coordinates"]) >= 2 and all(len(p) == 2 for p in g["coordinates"]), f["properties"]
        else:
            assert g["type"] == "Point" and len(g["coordinates"]) == 2, f["properties"]


def test_start_equal_to_goal_writes_valid_outputs(tiny_model, prepared_scenes, tmp_path, capsys) -> None:
    sc = prepared_scenes / "s00"
    grid = SceneGrid.from_dict(json.loads((sc / "meta.json").read_text())["grid"])
    x, y = grid.cell_to_world(20, 20)
    here = f"{float(x)!r},{float(y)!r}"
    out = tmp_path / "out"
    assert onboard_cli(["--model", str(tiny_model), "--scene", str(sc), "--start-utm", here, "--goal-utm", here,
                        "--out", str(out), "--k", "3", "--no-png"]) == 0
    gj = json.loads((out / "route.geojson").read_text())
    valid_geojson_geometries(gj)
    routes = [f for f in gj["features"] if f["properties"]["kind"] == "route"]
    assert len(routes) == 1 and routes[0]["geometry"]["type"] == "Point"  # already there: a point, length 0
    assert routes[0]["properties"]["length_m"] == 0.0
    lon, lat = routes[0]["geometry"]["coordinates"]
    assert np.allclose(from_wgs84(grid.crs, np.array([lon]), np.array([lat])), [[float(x)], [float(y)]], atol=1e-6)
    assert len(list(csv.DictReader((out / "route.csv").read_text().splitlines()))) == 1
    ns = {"g": "http://www.topografix.com/GPX/1/1"}
    assert len(etree.parse(str(out / "route.gpx")).findall(".//g:rtept", ns)) == 1
