"""map.yaml + map.pgm read back with map_server's loading rules and the static layer's interpretation."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from lightning_trav_deploy.nav2_map import cost_to_occupancy, map_frame_for, write_nav2_map
from lightning_trav_deploy.onboard import cli
from rasterio.crs import CRS

from lightning_trav import InputError
from lightning_trav.data.scene import read_meta
from lightning_trav.geo.grid import SceneGrid
from lightning_trav.geo.raster_io import read_geotiff
from lightning_trav.runtime.costmap_io import read_costmap

# -- an implementation of nav2_map_server map_io (loadMapYaml + loadMapFromFile) --------------


def read_pgm(path: Path) -> np.ndarray:
    """8-bit binary PGM (P5) with optional comment lines -> uint8 (rows top first)."""
    data = path.read_bytes()
    tokens, pos = [], 0
    while len(tokens) < 4:
        while data[pos:pos + 1].isspace():
            pos += 1
        if data[pos:pos + 1] == b"#":
            pos = data.index(b"\n", pos) + 1
            continue
        end = pos
        while not data[end:end + 1].isspace():
            end += 1
        tokens.append(data[pos:end].decode())
        pos = end
    magic, w, h, maxval = tokens[0], int(tokens[1]), int(tokens[2]), int(tokens[3])
    assert magic == "P5" and maxval == 255
    return np.frombuffer(data[pos + 1:pos + 1 + w * h], np.uint8).reshape(h, w)


def load_map_server(yaml_path: Path, mode: str | None = None) -> dict:
    """OccupancyGrid fields as map_server makes them: data row 0 is the image's BOTTOM row."""
    doc = yaml.safe_load(yaml_path.read_text())
    for key in ("image", "resolution", "origin", "free_thresh", "occupied_thresh", "negate"):
        assert key in doc, f"map_server requires '{key}'"
    assert len(doc["origin"]) == 3
    mode = mode or doc.get("mode", "trinary")
    shade = read_pgm(yaml_path.parent / doc["image"]).astype(np.float64) / 255.0  # grey: no alpha
    occ = shade if doc["negate"] else 1.0 - shade
    occ_t, free_t = float(doc["occupied_thresh"]), float(doc["free_thresh"])
    if mode == "trinary":
        cell = np.where(occ > occ_t, 100, np.where(occ < free_t, 0, -1))
    elif mode == "scale":  # alpha is opaque for a PGM, so never unknown
        cell = np.where(occ > occ_t, 100, np.where(occ < free_t, 0, np.rint((occ - free_t) / (occ_t - free_t) * 100.0)))
    elif mode == "raw":
        pct = np.round(shade * 255)
        cell = np.where((pct >= 0) & (pct <= 100), pct, -1)
    else:
        raise ValueError(mode)
    return {"data": cell.astype(np.int8)[::-1], "resolution": float(doc["resolution"]),
            "origin": tuple(float(v) for v in doc["origin"])}


def static_layer(value: np.ndarray, lethal_threshold: int = 100) -> np.ndarray:
    """nav2_costmap_2d StaticLayer::interpretValue, trinary_costmap false, track_unknown_space true."""
    v = value.astype(np.int16) & 0xFF  # int8 -1 is read as unsigned 255 = unknown_cost_value
    scaled = (v / lethal_threshold * 254).astype(np.int16)  # truncating cast to unsigned char
    return np.where(v == 255, 255, np.where(v >= lethal_threshold, 254, scaled))


# -- tests -------------------------------------------------------------------------------------
GRID = SceneGrid(CRS.from_epsg(32611), 400_000.0, 3_800_040.0, 2.0, 30, 20)


def example_cost() -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(3)
    c = rng.uniform(0.0, 1.0, GRID.shape)
    c[0, :5] = 0.0
    c[1, :5] = 1.0
    c[2, :3] = [1e-9, 0.999999, 1.5]
    c[3, :2] = np.nan
    unknown = np.zeros(GRID.shape, bool)
    unknown[4:6, 10:14] = True
    return c, unknown


def test_map_server_loads_the_planner_classes_and_origin(tmp_path) -> None:
    cost, unknown = example_cost()
    frame = map_frame_for(GRID, (400_010.0, 3_800_000.0))
    yaml_path, _ = write_nav2_map(tmp_path, cost, GRID, frame, lethal=1.0, unknown=unknown)
    m = load_map_server(yaml_path)
    grid_order = m["data"][::-1]  # back to north-first rows
    h, w = GRID.shape
    assert grid_order.shape == (h, w) and m["resolution"] == GRID.res
    unk = unknown | ~np.isfinite(cost)
    c = np.where(unk, 0.0, cost)
    assert np.array_equal(grid_order == -1, unk)
    assert np.array_equal(grid_order == 100, ~unk & (c >= 1.0))
    assert np.array_equal(grid_order == 0, ~unk & (c <= 0.0))
    mid = ~unk & (c > 0) & (c < 1.0)
    assert np.all((grid_order[mid] >= 1) & (grid_order[mid] <= 99))
    assert np.array_equal(grid_order[mid], np.ceil(c[mid] * 99).astype(np.int8))
    # the static layer reproduces the planner's classes: free, traversable, lethal, unknown
    layer = static_layer(grid_order)
    assert np.array_equal(layer == 255, unk) and np.array_equal(layer == 254, ~unk & (c >= 1.0))
    assert np.array_equal(layer == 0, ~unk & (c <= 0.0)) and np.all((layer[mid] >= 2) & (layer[mid] <= 251))
    # every cell's centre in the map frame lands on the grid cell's centre in UTM
    ox, oy, yaw = m["origin"]
    assert yaw == 0.0 and (ox, oy) == (400_000.0 - 400_010.0, 3_800_000.0 - 3_800_000.0)
    i, j = np.mgrid[0:h, 0:w]  # i = OccupancyGrid row, 0 at the bottom
    e, n = frame.to_utm(ox + (j + 0.5) * m["resolution"], oy + (i + 0.5) * m["resolution"])
    ge, gn = GRID.cell_to_world(h - 1 - i, j)
    assert np.allclose(e, ge, atol=1e-9) and np.allclose(n, gn, atol=1e-9)
    text = yaml_path.read_text()
    assert "map_frame_origin_utm: [400010.0, 3800000.0]" in text and "EPSG:32611" in text


def test_other_modes_misread_the_raw_map(tmp_path) -> None:
    """Why the YAML says raw: trinary and scale read free cells (pixel 0) as occupied."""
    cost, unknown = example_cost()
    yaml_path, _ = write_nav2_map(tmp_path, cost, GRID, map_frame_for(GRID), unknown=unknown)
    for mode in ("trinary", "scale"):
        free_row = load_map_server(yaml_path, mode)["data"][::-1][0, :5]
        assert np.all(free_row == 100), mode


def test_reader_follows_map_io_for_trinary_and_scale(tmp_path) -> None:
    pixels = np.array([[0, 254, 128, 140, 100]], np.uint8)  # occ = 1 - p/255
    (tmp_path / "m.pgm").write_bytes(b"P5\n# comment\n5 1\n255\n" + pixels.tobytes())
    base = (
        "image: m.pgm\nresolution: 0.5\norigin: [1.0, 2.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.25\n"
    )
    (tmp_path / "m.yaml").write_text(base + "mode: trinary\n")
    assert load_map_server(tmp_path / "m.yaml")["data"].tolist() == [[100, 0, -1, -1, -1]]
    # scale: (occ - 0.25) / 0.4 * 100, rint: 128 -> 62, 140 -> 50, 100 -> occ 0.608 -> 89
    assert load_map_server(tmp_path / "m.yaml", "scale")["data"].tolist() == [[100, 0, 62, 50, 89]]
    (tmp_path / "n.yaml").write_text(base.replace("negate: 0", "negate: 1") + "mode: trinary\n")
    assert load_map_server(tmp_path / "n.yaml")["data"].tolist() == [[0, 100, -1, -1, -1]]


def test_occupancy_coding() -> None:
    c = np.array([[0.0, 1e-9, 0.5, 0.999999, 1.0, np.nan]])
    assert cost_to_occupancy(c).tolist() == [[0, 1, 50, 99, 100, -1]]
    assert cost_to_occupancy(c, lethal=0.5).tolist() == [[0, 1, 100, 100, 100, -1]]


def test_map_frame_needs_utm() -> None:
    with pytest.raises(InputError, match="not UTM"):
        map_frame_for(SceneGrid(CRS.from_epsg(2992), 0.0, 0.0, 3.0, 4, 4))


def test_onboard_writes_the_nav2_map(tiny_model, prepared_scenes, tmp_path) -> None:
    """The constraints' lethal and unknown cells, and nothing else, are 100 / -1 and 254 / 255.

    Lethal: OSM water; unknown: no LiDAR with ``--no-lidar unknown``; in map.pgm and in the
    nav2 GeoTIFF.
    """
    sc = prepared_scenes / "s01"
    g = read_meta(sc).scene_grid
    out = tmp_path / "out"
    assert cli(["--model", str(tiny_model), "--scene", str(sc), "--out", str(out), "--tile", "32", "--no-png",
                "--map-origin-utm", f"{g.x0 + 7.0!r},{g.y0 - 20.0!r}", "--no-lidar", "unknown"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    mf = summary["map_frame"]
    assert mf["origin_utm"] == [g.x0 + 7.0, g.y0 - 20.0] and mf["utm_epsg"] == 26910 and mf["nav2_map"] == "map.yaml"
    m = load_map_server(out / "map.yaml")
    left, bottom, _, _ = g.bounds
    assert m["origin"] == (left - (g.x0 + 7.0), bottom - (g.y0 - 20.0), 0.0)
    cost, _ = read_costmap(out / "costmap.tif")
    valid, _ = read_geotiff(sc / "valid.tif")
    water, _ = read_geotiff(sc / "osm_water.tif")
    track, _ = read_geotiff(sc / "osm_track.tif")
    lethal = (water > 0) & (track == 0) & (valid > 0)
    assert lethal.any() and (valid == 0).any()
    np.testing.assert_array_equal(np.isnan(cost), valid == 0)
    want = cost_to_occupancy(cost.astype(np.float64))
    np.testing.assert_array_equal(m["data"][::-1], want)
    np.testing.assert_array_equal(want == -1, valid == 0)
    np.testing.assert_array_equal(want == 100, lethal)
    codes, _ = read_geotiff(out / "costmap_nav2.tif")
    np.testing.assert_array_equal(codes == 255, valid == 0)
    np.testing.assert_array_equal(codes == 254, lethal)
    assert summary["constraints"]["no_lidar"] == "unknown" and summary["unknown_cells"] == int((valid == 0).sum())
    assert summary["constraints_source"] == "defaults (the model records none), overridden by flags"
