"""The synthetic world generator: raw files in the dataset layout, truth kept apart, determinism."""

from __future__ import annotations

import json
from pathlib import Path

import laspy
import numpy as np
import pyogrio
import pyogrio.raw
import pytest
import rasterio
import shapely
from lxml import etree
from pyproj import Transformer

from lightning_trav.synth.cli import cli
from lightning_trav.synth.config import SynthConfig
from lightning_trav.synth.drivers import Driver
from lightning_trav.synth.motion import drive
from lightning_trav.synth.world import generate_world

SIZE, SCENES, SEED, DENSITY = 120.0, 2, 7, 4.0
NS = {"k": "http://www.opengis.net/kml/2.2", "gx": "http://www.google.com/kml/ext/2.2"}
GPX = "{http://www.topografix.com/GPX/1/1}"
MODALITIES = ("geotiff", "pointcloud", "OSM", "trajectories")


@pytest.fixture(scope="module")
def world(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny world made through the CLI (1 worker)."""
    out = tmp_path_factory.mktemp("synth")
    argv = ["--out", str(out), "--scenes", str(SCENES), "--seed", str(SEED), "--size-m", str(SIZE),
            "--density", str(DENSITY), "--workers", "1", "--quiet"]
    assert cli(argv) == 0
    return out


@pytest.fixture(scope="module")
def truth(world: Path) -> dict[str, dict]:
    return {f"synth{i:03d}": json.loads((world / "truth" / f"synth{i:03d}_drivers.json").read_text())
            for i in range(SCENES)}


def _kml_traces(path: Path) -> dict[str, tuple[list[str], np.ndarray]]:
    doc = etree.parse(str(path))
    out = {}
    for pm in doc.iterfind(".//k:Placemark", NS):
        track = pm.find("gx:Track", NS)
        when = [w.text for w in track.iterfind("k:when", NS)]
        coord = np.array([[float(v) for v in c.text.split()] for c in track.iterfind("gx:coord", NS)])
        out[pm.findtext("k:name", namespaces=NS)] = (when, coord)
    return out


def _gpx_traces(path: Path) -> dict[str, tuple[list[str], np.ndarray]]:
    doc = etree.parse(str(path))
    out = {}
    for trk in doc.iter(f"{GPX}trk"):
        pts = list(trk.iter(f"{GPX}trkpt"))
        when = [p.findtext(f"{GPX}time") for p in pts]
        coord = np.array([[float(p.get("lon")), float(p.get("lat")), float(p.findtext(f"{GPX}ele"))] for p in pts])
        out[trk.findtext(f"{GPX}name")] = (when, coord)
    return out


def _all_traces(world: Path, sid: str) -> dict:
    tr = _kml_traces(world / "trajectories" / f"{sid}.kml")
    gpx = world / "trajectories" / f"{sid}_extra.gpx"
    if gpx.exists():
        tr.update(_gpx_traces(gpx))
    return tr


def _seconds(when: list[str]) -> np.ndarray:
    assert all(w.endswith("Z") for w in when)
    t = np.array([np.datetime64(w[:-1]) for w in when]).astype("datetime64[s]").astype(np.int64)
    return (t - t[0]).astype(float)


def test_layout_and_truth_kept_apart(world: Path) -> None:
    for i in range(SCENES):
        sid = f"synth{i:03d}"
        for rel in (f"geotiff/{sid}.tif", f"pointcloud/{sid}.laz", f"OSM/{sid}.gpkg", f"trajectories/{sid}.kml",
                    f"truth/{sid}_cost.tif", f"truth/{sid}_drivers.json"):
            assert (world / rel).is_file(), rel
    for d in MODALITIES:  # nothing of the truth (nor temp files) sits among the inputs
        for p in (world / d).iterdir():
            assert "cost" not in p.name and "driver" not in p.name and "truth" not in p.name, p
            assert not p.name.startswith("."), p
    meta = json.loads((world / "truth" / "world.json").read_text())
    assert [s["id"] for s in meta["scenes"]] == ["synth000", "synth001"]
    assert meta["config"]["seed"] == SEED


def test_orthophoto_and_cost_rasters(world: Path) -> None:
    boxes = []
    for i in range(SCENES):
        sid = f"synth{i:03d}"
        with rasterio.open(world / "geotiff" / f"{sid}.tif") as src:
            assert src.count == 3 and src.dtypes == ("uint8",) * 3
            assert src.crs.to_epsg() == 26910
            assert src.res == pytest.approx((0.3, 0.3))
            assert src.width == src.height == round(SIZE / 0.3)
            rgb = src.read()
            b = src.bounds
        assert rgb.std() > 10 and 40 < rgb.mean() < 200  # an image, not a constant
        with rasterio.open(world / "truth" / f"{sid}_cost.tif") as src:
            cost = src.read(1)
            assert src.crs.to_epsg() == 26910 and src.bounds == b and src.dtypes[0] == "float32"
        assert cost.min() >= 0 and cost.max() <= 1 and np.isfinite(cost).all()
        assert (cost == 1.0).any() and (cost < 0.1).any()  # lethal cells and cheap ways exist
        boxes.append(shapely.box(*b))
    assert not boxes[0].intersects(boxes[1])  # spatially disjoint scenes, with a gap


def test_laz_is_las14_with_returns_classes_intensity_crs(world: Path) -> None:
    with rasterio.open(world / "geotiff" / "synth000.tif") as src:
        b = src.bounds
    las = laspy.read(world / "pointcloud" / "synth000.laz")
    h = las.header
    assert (h.version.major, h.version.minor) == (1, 4) and h.point_format.id == 6
    assert h.parse_crs().to_epsg() == 26910
    assert b.left <= las.x.min() and las.x.max() <= b.right and b.bottom <= las.y.min() and las.y.max() <= b.top
    density = len(las.points) / SIZE**2
    assert 0.8 * DENSITY < density < 1.6 * DENSITY
    cls = np.asarray(las.classification)
    assert set(np.unique(cls)) <= {2, 3, 4, 5, 9} and {2, 5} <= set(np.unique(cls))
    rn, nr = np.asarray(las.return_number), np.asarray(las.number_of_returns)
    assert ((rn >= 1) & (rn <= nr)).all() and nr.max() >= 3
    # Trees: canopy first returns above ground last returns of the same pulses.
    z = np.asarray(las.z)
    assert np.median(z[(cls == 5) & (rn == 1)]) > np.median(z[(cls == 2) & (rn == nr) & (nr > 1)])
    assert ((cls == 2) & (nr > 1) & (rn == nr)).sum() > 100  # ground seen through the canopy
    inten = np.asarray(las.intensity).astype(float)
    ground_single = inten[(cls == 2) & (nr == 1)]
    assert inten[cls == 5].mean() < ground_single.mean()
    if (cls == 9).any():
        assert inten[cls == 9].mean() < 0.5 * ground_single.mean()


def test_osm_gpkg_tags_and_partial_mapping(world: Path, truth: dict) -> None:
    tags_seen = set()
    for sid in truth:
        path = world / "OSM" / f"{sid}.gpkg"
        layers = {name for name, _ in pyogrio.list_layers(path)}
        assert "lines" in layers
        meta, _, geom, fields = pyogrio.raw.read(path, layer="lines")
        assert meta["crs"] == "EPSG:4326"
        names = list(meta["fields"])
        assert {"highway", "tracktype", "waterway"} <= set(names)
        hw = fields[names.index("highway")]
        tt = fields[names.index("tracktype")]
        ww = fields[names.index("waterway")]
        tags_seen |= {v for v in hw if v} | {f"waterway={v}" for v in ww if v}
        n_mapped = sum(w["mapped_in_osm"] for w in truth[sid]["ways"])
        assert sum(1 for v in hw if v) == n_mapped
        assert all(t is None or t.startswith("grade") for t in tt)
        assert all(h == "track" for h, t in zip(hw, tt) if t)
        lines = [shapely.from_wkb(g) for g in geom]
        assert all(g.geom_type == "LineString" and -124 < g.centroid.x < -122 and 43 < g.centroid.y < 45 for g in lines)
        if "multipolygons" in layers:
            m, _, _, f = pyogrio.raw.read(path, layer="multipolygons")
            assert set(f[list(m["fields"]).index("natural")]) == {"water"}
    assert any(h in tags_seen for h in ("unclassified", "service"))
    ways = [w for t in truth.values() for w in t["ways"]]
    assert any(not w["mapped_in_osm"] for w in ways if w["kind"] == "track")  # OSM maps the tracks only partly


def test_traces_have_timestamps_and_match_truth(world: Path, truth: dict) -> None:
    for sid, t in truth.items():
        traces = _all_traces(world, sid)
        assert set(traces) == {tr["id"] for tr in t["traces"]}
        for tr in t["traces"]:
            when, coord = traces[tr["id"]]
            assert len(when) == len(coord) == tr["n_fixes"] and len(when) > 10
            s = _seconds(when)
            assert (np.diff(s) >= 1).all()  # 1 Hz with the odd dropout
            assert np.median(np.diff(s)) == 1
            assert (np.abs(coord[:, 0] + 122.95) < 0.2).all() and (np.abs(coord[:, 1] - 44.05) < 0.2).all()
            assert tr["file"] in (f"{sid}.kml", f"{sid}_extra.gpx")
        assert (world / "trajectories" / f"{sid}_extra.gpx").exists()


def test_speeds_stops_corridors_and_outside_parts(world: Path, truth: dict) -> None:
    to_utm = Transformer.from_crs(4326, 26910, always_xy=True)
    speeds = {"vehicle": [], "walking": [], "stationary": []}
    outside = 0
    with rasterio.open(world / "geotiff" / "synth000.tif") as src:
        b0 = src.bounds
    for sid, t in truth.items():
        traces = _all_traces(world, sid)
        for tr in t["traces"]:
            when, coord = traces[tr["id"]]
            x, y = to_utm.transform(coord[:, 0], coord[:, 1])
            s = _seconds(when)
            # Speed over 10 s windows: averages out the GPS noise.
            k = 10
            v = np.hypot(x[k:] - x[:-k], y[k:] - y[:-k]) / (s[k:] - s[:-k])
            moving = v[v > 1.5] if tr["kind"] == "vehicle" else v  # vehicles' stops are left out
            speeds[tr["kind"]].append(float(np.median(moving)))
            if tr["outside_m"] > 0:
                outside += 1
                assert tr["share_fixes_inside"] < 1.0
        for od in t["od_pairs"]:
            assert len(od["dense_traces"]) >= 3 and len(od["alternative_traces"]) >= 1
        assert any(tr["stops"] for tr in t["traces"])
        assert all(tr["length_m"] <= 2000.0 for tr in t["traces"])
    assert outside >= 1
    assert all(3.0 <= v <= 12.5 for v in speeds["vehicle"])
    assert speeds["walking"] and all(0.6 <= v <= 2.0 for v in speeds["walking"])
    assert all(v < 0.7 for v in speeds["stationary"])
    assert b0.left > 500000  # UTM 10N metres


def test_drivers_prefer_cheap_ground(world: Path, truth: dict) -> None:
    """Vehicle fixes inside the scene sit on cheaper ground than the scene average."""
    to_utm = Transformer.from_crs(4326, 26910, always_xy=True)
    with rasterio.open(world / "truth" / "synth000_cost.tif") as src:
        cost = src.read(1)
        tf = src.transform
    on = []
    for tr in truth["synth000"]["traces"]:
        if tr["kind"] != "vehicle":
            continue
        _, coord = _all_traces(world, "synth000")[tr["id"]]
        x, y = to_utm.transform(coord[:, 0], coord[:, 1])
        c = np.floor((np.asarray(x) - tf.c) / tf.a).astype(int)
        r = np.floor((np.asarray(y) - tf.f) / tf.e).astype(int)
        ok = (r >= 0) & (r < cost.shape[0]) & (c >= 0) & (c < cost.shape[1])
        on.append(cost[r[ok], c[ok]])
    on = np.concatenate(on)
    assert np.median(on) < 0.75 * np.median(cost)  # GPS error (1-3 m) spills fixes off the ways


def test_deterministic_per_seed_and_independent_of_workers(world: Path, tmp_path: Path) -> None:
    cfg = SynthConfig(n_scenes=SCENES, seed=SEED, size_m=SIZE, density=DENSITY)
    generate_world(cfg, tmp_path, workers=2, progress=False)
    for rel in ("pointcloud/synth001.laz", "geotiff/synth001.tif", "trajectories/synth001.kml",
                "trajectories/synth000_extra.gpx", "truth/synth000_drivers.json", "truth/synth001_cost.tif"):
        assert (tmp_path / rel).read_bytes() == (world / rel).read_bytes(), rel
    for sid in ("synth000", "synth001"):
        a = pyogrio.raw.read(world / "OSM" / f"{sid}.gpkg", layer="lines")
        b = pyogrio.raw.read(tmp_path / "OSM" / f"{sid}.gpkg", layer="lines")
        assert list(a[2]) == list(b[2]) and all(np.array_equal(x, y) for x, y in zip(a[3], b[3]))
    other = tmp_path / "other"
    generate_world(SynthConfig(n_scenes=1, seed=SEED + 1, size_m=SIZE, density=DENSITY), other, progress=False)
    cost = "truth/synth000_cost.tif"
    with rasterio.open(other / cost) as s1, rasterio.open(world / cost) as s2:
        assert not np.array_equal(s1.read(1), s2.read(1))


def test_motion_stops_are_zero_speed_and_speeds_bounded() -> None:
    rng = np.random.default_rng(3)
    xy = np.stack([np.linspace(0, 800, 200), np.zeros(200)], axis=1)
    drv = Driver(9.0, 1.0, 0.1, 0.05, 0.0, 2.0, 2.0, 30.0)
    fx = drive(rng, xy, lambda p: np.full(len(p), 0.2), drv, "vehicle", stop_prob=1.0)
    assert fx.stops
    v = np.hypot(*np.diff(fx.xy_true, axis=0).T) / np.diff(fx.t)
    assert v.max() <= 9.0 + 1e-6 and np.median(v) > 3.0
    for st in fx.stops:
        inside = (fx.t > st["t"] + 1) & (fx.t < st["t"] + st["duration_s"] - 1)
        assert inside.sum() > 5
        assert np.ptp(fx.xy_true[inside], axis=0).max() < 1e-6  # parked: the truth does not move
        assert np.ptp(fx.xy[inside], axis=0).max() > 0.1  # but the GPS jitters


@pytest.mark.parametrize("argv,msg", [
    (["--scenes", "0"], "--scenes"),
    (["--size-m", "100", "--img-res", "0.7"], "--img-res"),
    (["--density", "0"], "--density"),
    (["--workers", "0"], "--workers"),
])
def test_cli_bad_options(tmp_path: Path, capsys: pytest.CaptureFixture, argv: list[str], msg: str) -> None:
    assert cli(["--out", str(tmp_path / "w"), "--quiet", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and msg in err and err.count("\n") == 1
    assert not (tmp_path / "w").exists()


def test_out_must_be_a_folder_and_stale_scenes_are_reported(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    f = tmp_path / "file"
    f.write_text("x")
    assert cli(["--out", str(f), "--quiet"]) == 2
    assert "exists and is not a folder" in capsys.readouterr().err
    (tmp_path / "w" / "pointcloud").mkdir(parents=True)
    (tmp_path / "w" / "pointcloud" / "synth005.laz").write_bytes(b"")
    generate_world(SynthConfig(n_scenes=1, seed=0, size_m=60.0, density=2.0), tmp_path / "w", progress=False)
    assert "synth005" in capsys.readouterr().err


@pytest.mark.slow
def test_full_size_scene_traces_long_enough(tmp_path: Path) -> None:
    """A default 300 m scene: vehicle traces wander 300-2000 m, point density near the default."""
    world = generate_world(SynthConfig(n_scenes=1, seed=1), tmp_path, progress=False)
    t = json.loads((tmp_path / "truth" / "synth000_drivers.json").read_text())
    veh = [tr["length_m"] for tr in t["traces"] if tr["kind"] == "vehicle"]
    assert len(veh) >= 15 and min(veh) >= 250 and max(veh) <= 2000 and np.median(veh) >= 400
    assert 9.0 < world["scenes"][0]["point_density"] < 14.0
