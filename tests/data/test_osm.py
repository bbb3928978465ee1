"""OSM readers (GPKG any layers/CRS, GeoJSON, .osm, .osm.gz, .pbf), class mapping, masks, bad files."""

from __future__ import annotations

import gzip
import json
from pathlib import Path

import numpy as np
import pytest
import shapely

from lightning_trav import InputError
from lightning_trav.data.raw.osm import (
    MASKS,
    OsmFeatures,
    osm_summary,
    rasterize_osm,
    read_osm,
    way_class,
    way_width_m,
)
from lightning_trav.data.raw.rasterize import polyline_cells
from lightning_trav.geo.crs import from_wgs84, to_wgs84, transformer, utm_crs_for
from lightning_trav.geo.grid import SceneGrid

CRS = "EPSG:32633"
X0, Y0 = 450_000.0, 5_100_000.0
GRID = SceneGrid.from_bounds(CRS, X0, Y0, X0 + 400.0, Y0 + 300.0, 1.0)  # 400 x 300 cells of 1 m

# the test world, in the grid CRS: name -> (coords, tags); "far" lies 5 km outside the scene
LINES = {
    "track": ([(X0 + 10, Y0 + 100.5), (X0 + 390, Y0 + 100.5)], {"highway": "track", "tracktype": "grade2"}),
    "path": ([(X0 + 20.3, Y0 + 20.7), (X0 + 300.6, Y0 + 280.2)], {"highway": "path"}),
    "road": ([(X0 + 200.5, Y0 + 5), (X0 + 200.5, Y0 + 295)], {"highway": "residential", "name": "Dorfstraße"}),
    "stream": ([(X0 + 5, Y0 + 250.5), (X0 + 395, Y0 + 250.5)], {"waterway": "stream"}),
    "tunnel": ([(X0 + 10, Y0 + 50.5), (X0 + 390, Y0 + 50.5)], {"highway": "track", "tunnel": "yes"}),
    "wide": ([(X0 + 10, Y0 + 150.5), (X0 + 150, Y0 + 150.5)], {"highway": "track", "width": "8"}),
    "proposed": ([(X0 + 10, Y0 + 200.5), (X0 + 390, Y0 + 200.5)], {"highway": "proposed"}),
    "far": ([(X0 + 5000, Y0 + 5000), (X0 + 5300, Y0 + 5000)], {"highway": "track"}),
}
LAKE = [(X0 + 300, Y0 + 20), (X0 + 360, Y0 + 20), (X0 + 360, Y0 + 80), (X0 + 300, Y0 + 80), (X0 + 300, Y0 + 20)]
POND_OUTER = [(X0 + 30, Y0 + 180), (X0 + 90, Y0 + 180), (X0 + 90, Y0 + 240), (X0 + 30, Y0 + 240), (X0 + 30, Y0 + 180)]
POND_HOLE = [(X0 + 50, Y0 + 200), (X0 + 70, Y0 + 200), (X0 + 70, Y0 + 220), (X0 + 50, Y0 + 220), (X0 + 50, Y0 + 200)]


def _ll(coords: list[tuple[float, float]]) -> list[tuple[float, float]]:
    x, y = np.array(coords).T
    lon, lat = to_wgs84(CRS, x, y)
    return list(zip(np.asarray(lon).tolist(), np.asarray(lat).tolist()))


def _check_world(feats: OsmFeatures, with_hole: bool = True) -> None:
    """What every reader must return for the test world, read with the grid's bounds."""
    names = sorted(t.get("name", "") for _, t in feats.ways)
    assert "Dorfstraße" in names
    assert feats.count("highway") == 6 and feats.count("highway", "track") == 3  # 'far' clipped away
    assert feats.count("tracktype", "grade2") == 1 and feats.count("waterway", "stream") == 1
    track = next(g for g, t in feats.ways if t.get("tracktype") == "grade2")
    np.testing.assert_allclose(np.asarray(track.coords)[0], LINES["track"][0][0], atol=0.01)  # reprojected
    areas = sorted(g.area for g, _ in feats.water_polygons)
    want = [60 * 60 - (400 if with_hole else 0), 60 * 60]
    np.testing.assert_allclose(areas, sorted(want), rtol=1e-3)


# ---------------------------------------------------------------------------------------------
# writers


def _write_gpkg(path: Path) -> None:
    import pyogrio.raw

    def lines_layer(layer: str, crs: str, names: list[str]) -> None:
        tr = transformer(CRS, crs)
        geoms = [shapely.LineString(np.column_stack(tr.transform(*np.array(LINES[n][0]).T))) for n in names]
        fields = ["highway", "tracktype", "waterway", "tunnel", "width", "name", "other"]
        data = [np.array([LINES[n][1].get(f) for n in names], dtype=object) for f in fields]
        pyogrio.raw.write(path, shapely.to_wkb(geoms), data, fields, layer=layer, driver="GPKG",
                          geometry_type="LineString", crs=crs, append=path.exists())

    lines_layer("Wege und Strassen", "EPSG:3857", ["track", "road", "tunnel", "proposed", "far"])
    lines_layer("bäche", "EPSG:4326", ["stream", "wide"])
    # a layer as GDAL's OSM driver writes it: rare keys in the other_tags hstore
    other = np.array(['"tracktype"=>"grade5","surface"=>"gravel"'], dtype=object)
    geom = shapely.to_wkb([shapely.LineString(_ll(LINES["path"][0]))])
    pyogrio.raw.write(path, geom, [np.array(["path"], dtype=object), other], ["highway", "other_tags"],
                      layer="lines", driver="GPKG", geometry_type="LineString", crs="EPSG:4326", append=True)
    polys = [shapely.Polygon(_ll(LAKE)), shapely.Polygon(_ll(POND_OUTER), [_ll(POND_HOLE)])]
    pyogrio.raw.write(path, shapely.to_wkb(polys), [np.array(["water", None], dtype=object),
                                                     np.array([None, "pond"], dtype=object)],
                      ["natural", "water"], layer="Gewässer", driver="GPKG", geometry_type="Polygon",
                      crs="EPSG:4326", append=True)
    pts = shapely.to_wkb([shapely.Point(_ll([(X0 + 10, Y0 + 10)])[0])])
    pyogrio.raw.write(path, pts, [np.array(["bus_stop"], dtype=object)], ["highway"], layer="pois",
                      driver="GPKG", geometry_type="Point", crs="EPSG:4326", append=True)


def _osm_objects() -> tuple[list, list, list]:
    """(nodes [(id, lon, lat)], ways [(id, node ids, tags)], relations [(id, members, tags)])."""
    nodes, ways, rels = [], [], []
    nid = 1

    def add_nodes(coords: list) -> list[int]:
        nonlocal nid
        ids = []
        for lon, lat in _ll(coords):
            nodes.append((nid, lon, lat))
            ids.append(nid)
            nid += 1
        return ids

    for k, (coords, tags) in enumerate(LINES.values()):
        ways.append((100 + k, add_nodes(coords), tags))
    lake = add_nodes(LAKE[:-1])
    ways.append((200, lake + lake[:1], {"natural": "water"}))
    outer, hole = add_nodes(POND_OUTER[:-1]), add_nodes(POND_HOLE[:-1])
    ways.append((201, outer + outer[:1], {}))
    ways.append((202, hole + hole[:1], {}))
    rels.append((300, [("w", 201, "outer"), ("w", 202, "inner")], {"type": "multipolygon", "water": "pond"}))
    return nodes, ways, rels


def _osm_xml() -> str:
    nodes, ways, rels = _osm_objects()
    out = ['<?xml version="1.0" encoding="UTF-8"?>', '<osm version="0.6" generator="test">']

    def tags_xml(tags: dict) -> str:
        return "".join(f'<tag k="{k}" v="{v}"/>' for k, v in tags.items())

    out += [f'<node id="{i}" version="1" lat="{lat:.7f}" lon="{lon:.7f}"/>' for i, lon, lat in nodes]
    for i, nd, t in ways:
        refs = "".join(f'<nd ref="{n}"/>' for n in nd)
        out.append(f'<way id="{i}" version="1">{refs}{tags_xml(t)}</way>')
    out += [f'<relation id="{i}" version="1">'
            + "".join(f'<member type="way" ref="{r}" role="{role}"/>' for _, r, role in m) + tags_xml(t) + "</relation>"
            for i, m, t in rels]
    out.append("</osm>")
    return "\n".join(out)


def _write_pbf(path: Path) -> None:
    import osmium

    nodes, ways, rels = _osm_objects()
    with osmium.SimpleWriter(str(path)) as w:
        for i, lon, lat in nodes:
            w.add_node(osmium.osm.mutable.Node(id=i, version=1, location=osmium.osm.Location(lon, lat), tags={}))
        for i, nd, t in ways:
            w.add_way(osmium.osm.mutable.Way(id=i, version=1, nodes=nd, tags=t))
        for i, m, t in rels:
            w.add_relation(osmium.osm.mutable.Relation(id=i, version=1, members=m, tags=t))


# ---------------------------------------------------------------------------------------------
# readers


def test_gpkg_any_layer_names_and_crs(tmp_path: Path) -> None:
    p = tmp_path / "scene.gpkg"
    _write_gpkg(p)
    feats = read_osm(p, CRS, GRID.bounds)
    _check_world(feats)
    path = next(t for _, t in feats.ways if t.get("highway") == "path")
    assert path["tracktype"] == "grade5" and path["surface"] == "gravel"  # from other_tags
    everything = read_osm(p, CRS)  # no bounds: nothing clipped
    assert everything.count("highway", "track") == 4


def test_geojson(tmp_path: Path) -> None:
    feats = [{"type": "Feature", "properties": tags, "geometry": {"type": "LineString", "coordinates": _ll(c)}}
             for c, tags in LINES.values()]
    feats.append({"type": "Feature", "properties": {"natural": "water"},
                  "geometry": {"type": "Polygon", "coordinates": [_ll(LAKE)]}})
    feats.append({"type": "Feature", "properties": {"water": "pond"},
                  "geometry": {"type": "Polygon", "coordinates": [_ll(POND_OUTER), _ll(POND_HOLE)]}})
    p = tmp_path / "osm.geojson"
    p.write_text(json.dumps({"type": "FeatureCollection", "features": feats}))
    _check_world(read_osm(p, CRS, GRID.bounds))


def test_osm_xml_gz_and_pbf(tmp_path: Path) -> None:
    xml = tmp_path / "scene.osm"
    xml.write_text(_osm_xml())
    gz = tmp_path / "scene.osm.gz"
    gz.write_bytes(gzip.compress(_osm_xml().encode()))
    pbf = tmp_path / "scene.osm.pbf"
    _write_pbf(pbf)
    results = [read_osm(p, CRS, GRID.bounds) for p in (xml, gz, pbf)]
    for feats in results:
        _check_world(feats)  # closed way and multipolygon relation (with its hole) both assembled
    assert len({len(f.ways) for f in results}) == 1


def test_way_cut_by_extract_border_and_upper_case_columns(tmp_path: Path) -> None:
    import pyogrio.raw

    ll = _ll([(X0 + 10 + 40 * i, Y0 + 100.5) for i in range(5)])
    nodes = "".join(f'<node id="{i + 1}" version="1" lat="{la:.7f}" lon="{lo:.7f}"/>' for i, (lo, la) in enumerate(ll))
    refs = "".join(f'<nd ref="{r}"/>' for r in (1, 2, 999, 3, 4, 5))  # node 999 is not in the extract
    p = tmp_path / "cut.osm"
    p.write_text(f'<osm version="0.6">{nodes}<way id="1" version="1">{refs}<tag k="highway" v="track"/></way></osm>')
    feats = read_osm(p, CRS, GRID.bounds)
    assert sorted(round(g.length) for g, _ in feats.ways) == [40, 80]
    q = tmp_path / "upper.gpkg"
    pyogrio.raw.write(q, shapely.to_wkb([shapely.LineString(ll)]), [np.array(["track"], dtype=object),
                      np.array(["grade1"], dtype=object)], ["HIGHWAY", "TrackType"], layer="Wege",
                      driver="GPKG", geometry_type="LineString", crs="EPSG:4326")
    (way,) = read_osm(q, CRS, GRID.bounds).ways
    assert way[1] == {"highway": "track", "tracktype": "grade1"}


def test_bad_osm_files(tmp_path: Path) -> None:
    cases = {
        "missing.gpkg": (None, "file not found"),
        "empty.osm.pbf": (b"", "empty file"),
        "junk.gpkg": (b"not a geopackage at all" * 10, "not a readable vector file"),
        "junk.osm.pbf": (b"\x00\x01garbage" * 50, "not a readable OSM file"),
        "junk.osm": (b"<osm><node id='1' lat='x'", "not a readable OSM file"),
    }
    for name, (data, problem) in cases.items():
        p = tmp_path / name
        if data is not None:
            p.write_bytes(data)
        with pytest.raises(InputError) as exc:
            read_osm(p, CRS, GRID.bounds)
        msg = str(exc.value)
        assert msg.startswith(f"{p}: ") and problem in msg and "\n" not in msg, msg


@pytest.mark.filterwarnings("ignore:.crs. was not provided")
def test_layer_without_crs(tmp_path: Path) -> None:
    import pyogrio.raw

    geom = shapely.to_wkb([shapely.LineString(LINES["track"][0])])  # projected numbers, no CRS
    p = tmp_path / "nocrs.gpkg"
    pyogrio.raw.write(p, geom, [np.array(["track"], dtype=object)], ["highway"], layer="l", driver="GPKG",
                      geometry_type="LineString")
    with pytest.raises(InputError, match="has no CRS"):
        read_osm(p, CRS, GRID.bounds)
    q = tmp_path / "nocrs_ll.gpkg"  # lon/lat numbers without a CRS are taken as WGS84
    pyogrio.raw.write(q, shapely.to_wkb([shapely.LineString(_ll(LINES["track"][0]))]),
                      [np.array(["track"], dtype=object)], ["highway"], layer="l", driver="GPKG",
                      geometry_type="LineString")
    assert read_osm(q, CRS, GRID.bounds).count("highway", "track") == 1


def test_crs_that_cannot_be_transformed(tmp_path: Path) -> None:
    import pyogrio.raw

    local = 'LOCAL_CS["site grid",LOCAL_DATUM["site",32767],UNIT["metre",1],AXIS["X",EAST],AXIS["Y",NORTH]]'
    p = tmp_path / "local.gpkg"
    pyogrio.raw.write(p, shapely.to_wkb([shapely.LineString([(0, 0), (100, 0)])]), [np.array(["track"], dtype=object)],
                      ["highway"], layer="l", driver="GPKG", geometry_type="LineString", crs=local)
    with pytest.raises(InputError, match="cannot transform to the scene CRS") as exc:
        read_osm(p, CRS, GRID.bounds)
    assert str(exc.value).startswith(f"{p}: ")


# ---------------------------------------------------------------------------------------------
# class mapping and masks


def test_class_mapping() -> None:
    assert way_class({"highway": "motorway_link"}) == "osm_road"
    assert way_class({"highway": "service"}) == "osm_road"
    assert way_class({"highway": "track", "tracktype": "grade4"}) == "osm_track"
    assert way_class({"highway": "steps"}) == "osm_path"
    assert way_class({"highway": "bridleway"}) == "osm_path"
    assert way_class({"waterway": "ditch"}) == "osm_water"
    assert way_class({"waterway": "stream", "tunnel": "culvert"}) is None
    assert way_class({"waterway": "dam"}) is None
    assert way_class({"highway": "track", "tunnel": "yes"}) is None
    assert way_class({"highway": "construction"}) is None
    assert way_width_m({"highway": "track", "width": "4.5 m"}) == 4.5
    assert way_width_m({"highway": "track", "width": "narrow"}) == 3.0
    assert way_width_m({"waterway": "river"}) == 10.0


def test_rasterize_masks(tmp_path: Path) -> None:
    p = tmp_path / "scene.osm"
    p.write_text(_osm_xml())
    feats = read_osm(p, CRS, GRID.bounds)
    masks = rasterize_osm(feats, GRID)
    assert tuple(masks) == MASKS
    assert all(m.dtype == np.uint8 and m.shape == GRID.shape and set(np.unique(m)) <= {0, 1} for m in masks.values())
    road, track, path, water = (masks[k] for k in MASKS)
    # the 3 m track along y = Y0 + 100.5 (row 199): rows 198..200, from x = 10 to 390
    assert track[196:203, 100].tolist() == [0, 0, 1, 1, 1, 0, 0]
    assert track[199, 10:390].all() and track[199, 395:].sum() == 0
    assert track[249, :].sum() == 0  # tunnel (y = Y0 + 50.5, row 249) not burned
    assert track[146:154, 100].all() and track[140:145, 100].sum() == 0  # width=8 widens the track
    assert track[99, :].sum() == 0  # highway=proposed not burned
    # the 1 m path is narrower than a cell: still a gap-free chain
    rows, cols = polyline_cells(GRID, np.array(LINES["path"][0]))
    assert path[rows, cols].all()
    assert road[5:295, 200].all() and road[150, 198:203].all() and road[150, 190:196].sum() == 0
    # water: stream (2 m, row 49) and the two polygons (lake 60 x 60, pond 60 x 60 minus a 20 x 20 hole)
    assert water[49, 5:395].all()
    assert water[250:280, 310:350].all()
    assert water[80:100, 50:70].sum() == 0  # the pond's hole
    assert int(water.sum()) == pytest.approx(3600 + 3200 + 390 * 2, rel=0.03)
    with pytest.raises(ValueError):
        rasterize_osm(OsmFeatures(utm_crs_for(9.0, 50.0)), GRID)
    empty = rasterize_osm(OsmFeatures(GRID.crs), GRID)
    assert all(m.sum() == 0 for m in empty.values())


# ---------------------------------------------------------------------------------------------
# real samples


@pytest.mark.real
def test_real_bayreuth_osm_gz(real_data: Path) -> None:
    feats = read_osm(real_data / "osm" / "north-bayreuth.osm.gz", "EPSG:4326")
    assert feats.count("highway", "track") == 900 and feats.count("tracktype") == 713
    assert feats.count("highway", "path") == 197 and feats.count("waterway") == 228
    _rasterise_part(real_data / "osm" / "north-bayreuth.osm.gz", 11.55, 50.0)


@pytest.mark.real
def test_real_andorra_pbf(real_data: Path) -> None:
    feats = read_osm(real_data / "osm" / "andorra.osm.pbf", "EPSG:4326")
    assert feats.count("highway", "track") == 152 and feats.count("highway", "path") == 211
    assert feats.count("waterway") == 146 and len(feats.water_polygons) > 0
    _rasterise_part(real_data / "osm" / "andorra.osm.pbf", 1.55, 42.55)


def _rasterise_part(path: Path, lon: float, lat: float) -> None:
    """A 3 km UTM scene inside the extract: bounded read, every class present, masks on the grid."""
    crs = utm_crs_for(lon, lat)
    x, y = from_wgs84(crs, lon, lat)
    grid = SceneGrid.from_bounds(crs, x - 1500, y - 1500, x + 1500, y + 1500, 2.0)
    feats = read_osm(path, crs, grid.bounds)
    summary = osm_summary(feats)
    assert all(summary[f"n_{m}"] > 0 for m in MASKS), summary
    left, bottom, right, top = grid.bounds
    for g, _ in feats.ways:  # clipped to the bounds plus the 100 m margin
        b = g.bounds
        assert b[0] >= left - 100.01 and b[2] <= right + 100.01 and b[1] >= bottom - 100.01 and b[3] <= top + 100.01
    masks = rasterize_osm(feats, grid)
    for m in MASKS:
        assert 0 < masks[m].mean() < 0.2, m
