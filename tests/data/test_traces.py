"""GPS traces: GPX/KML readers, bad-file errors, the vehicle-speed filter, augmentation, GeoJSON, OSM share."""

from __future__ import annotations

import json
import zipfile
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pytest
import shapely

from lightning_trav import InputError
from lightning_trav.data.osm import OsmFeatures
from lightning_trav.data.rasterize import polyline_cells
from lightning_trav.data.scene import load_trajectories
from lightning_trav.data.traces import (
    Trace,
    TraceFilterConfig,
    Trajectory,
    augment_trajectories,
    filter_traces,
    parse_time,
    read_traces,
    share_outside_osm,
    trace_xy,
    traces_to_trajectories,
    trajectories_geojson,
)
from lightning_trav.geo.crs import from_wgs84, to_wgs84, utm_crs_for
from lightning_trav.geo.grid import SceneGrid

CRS = "EPSG:32633"
X0, Y0 = 450_000.0, 5_100_000.0  # about 14.4 E, 46.0 N
GRID = SceneGrid.from_bounds(CRS, X0, Y0, X0 + 2000.0, Y0 + 2000.0, 2.0)
T0 = 1_600_000_000.0


def _iso(t: float) -> str:
    return datetime.fromtimestamp(t, tz=UTC).strftime("%Y-%m-%dT%H:%M:%S.%fZ")


def _drive(
    waypoints: list[tuple[float, float]], speed: float, dt: float = 1.0, noise: float = 1.5, seed: int = 0,
    stop_at: float | None = None, stop_s: float = 0.0, name: str = "drive", file: str = "mem.gpx",
) -> Trace:
    """A trace along world waypoints (grid CRS) at constant speed with GPS noise and an optional stop."""
    rng = np.random.default_rng(seed)
    wp = np.asarray(waypoints, dtype=float)
    s = np.r_[0.0, np.cumsum(np.hypot(*np.diff(wp, axis=0).T))]
    times, dists = [], []
    t, d = 0.0, 0.0
    stopped = 0.0
    while d <= s[-1]:
        times.append(t)
        dists.append(d)
        t += dt
        if stop_at is not None and d >= stop_at and stopped < stop_s:
            stopped += dt
        else:
            d += speed * dt
    dists = np.array(dists)
    x = np.interp(dists, s, wp[:, 0]) + rng.normal(0, noise, len(dists))
    y = np.interp(dists, s, wp[:, 1]) + rng.normal(0, noise, len(dists))
    lon, lat = to_wgs84(CRS, x, y)
    return Trace(file, name, np.asarray(lon), np.asarray(lat), T0 + np.array(times))


def _gpx(traces: list[Trace], version: str = "1.1", route: bool = False) -> str:
    ns = "http://www.topografix.com/GPX/1/1" if version == "1.1" else "http://www.topografix.com/GPX/1/0"
    body = []
    for tr in traces:
        pts = "".join(
            f'<{"rtept" if route else "trkpt"} lat="{la:.8f}" lon="{lo:.8f}"><ele>100</ele>'
            + (f"<time>{_iso(t)}</time>" if tr.t is not None else "")
            + f'</{"rtept" if route else "trkpt"}>'
            for lo, la, t in zip(tr.lon, tr.lat, tr.t if tr.t is not None else [None] * len(tr))
        )
        if route:
            body.append(f"<rte><name>{tr.name}</name>{pts}</rte>")
        else:
            body.append(f"<trk><name>{tr.name}</name><trkseg>{pts}</trkseg></trk>")
    return f'<?xml version="1.0" encoding="UTF-8"?>\n<gpx version="{version}" creator="test" xmlns="{ns}">{"".join(body)}</gpx>'


def _kml_gx_track(traces: list[Trace]) -> str:
    pms = []
    for tr in traces:
        whens = "".join(f"<when>{_iso(t)}</when>" for t in tr.t)
        coords = "".join(f"<gx:coord>{lo:.8f} {la:.8f} 100</gx:coord>" for lo, la in zip(tr.lon, tr.lat))
        pms.append(f"<Placemark><name>{tr.name}</name><gx:Track>{whens}{coords}</gx:Track></Placemark>")
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n<kml xmlns="http://www.opengis.net/kml/2.2" '
        f'xmlns:gx="http://www.google.com/kml/ext/2.2"><Document>{"".join(pms)}</Document></kml>'
    )


def _coords(tr: Trace) -> str:
    return " ".join(f"{lo:.8f},{la:.8f},100" for lo, la in zip(tr.lon, tr.lat))


def _write(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


# ---------------------------------------------------------------------------------------------
# readers


def test_parse_time_variants() -> None:
    assert parse_time("2020-12-18T06:15:50Z") == 1608272150.0
    assert parse_time("2020-12-18T07:15:50+01:00") == 1608272150.0
    assert parse_time("2020-12-18T01:15:50-0500") == 1608272150.0
    assert parse_time("2020-12-18 06:15:50") == 1608272150.0  # no zone: UTC
    assert parse_time("1901-12-13T20:45:52.2073437Z") == pytest.approx(-2147483647.7926563, abs=1e-6)
    assert parse_time("2020-12-18") == 1608249600.0
    for bad in ("", "yesterday", "2020-13-01T00:00:00Z", "18/12/2020 06:15"):
        with pytest.raises(ValueError):
            parse_time(bad)


@pytest.mark.parametrize("version", ["1.0", "1.1"])
def test_gpx_tracks_segments_and_times(tmp_path: Path, version: str) -> None:
    a = _drive([(X0 + 100, Y0 + 100), (X0 + 900, Y0 + 100)], 8.0, name="a")
    b = _drive([(X0 + 100, Y0 + 500), (X0 + 100, Y0 + 1500)], 8.0, name="b", seed=1)
    p = _write(tmp_path, "two.gpx", _gpx([a, b], version))
    got = read_traces(p)
    assert [t.name for t in got] == ["a", "b"]
    np.testing.assert_allclose(got[0].lon, a.lon, atol=1e-8)
    np.testing.assert_allclose(got[1].lat, b.lat, atol=1e-8)
    np.testing.assert_allclose(got[0].t, a.t, atol=1e-3)
    assert got[0].file == got[1].file == str(p)


def test_gpx_multiple_segments_and_route(tmp_path: Path) -> None:
    a = _drive([(X0, Y0), (X0 + 300, Y0)], 8.0)
    seg = "".join(f'<trkpt lat="{la}" lon="{lo}"><time>{_iso(t)}</time></trkpt>' for lo, la, t in zip(a.lon, a.lat, a.t))
    text = (f'<gpx xmlns="http://www.topografix.com/GPX/1/1" version="1.1"><trk><name>log</name>'
            f"<trkseg>{seg}</trkseg><trkseg></trkseg><trkseg>{seg}</trkseg></trk></gpx>")
    got = read_traces(_write(tmp_path, "segs.gpx", text))
    assert [t.name for t in got] == ["log /0", "log /1"] and len(got[0]) == len(a)
    rte = read_traces(_write(tmp_path, "rte.gpx", _gpx([a], route=True)))
    assert len(rte) == 1 and len(rte[0]) == len(a) and rte[0].t is not None


def test_kml_gx_track_and_kmz(tmp_path: Path) -> None:
    a = _drive([(X0, Y0), (X0 + 500, Y0 + 500)], 8.0, name="first")
    b = _drive([(X0, Y0 + 900), (X0 + 700, Y0 + 900)], 9.0, name="second", seed=2)
    text = _kml_gx_track([a, b])
    got = read_traces(_write(tmp_path, "s.kml", text))
    assert [t.name for t in got] == ["first", "second"]
    np.testing.assert_allclose(got[1].lon, b.lon, atol=1e-8)
    np.testing.assert_allclose(got[1].t, b.t, atol=1e-3)
    kmz = tmp_path / "s.kmz"
    with zipfile.ZipFile(kmz, "w") as zf:
        zf.writestr("doc.kml", text)
    assert [len(t) for t in read_traces(kmz)] == [len(a), len(b)]


def test_kml_linestring_variants_and_point_series(tmp_path: Path) -> None:
    a = _drive([(X0, Y0), (X0 + 600, Y0)], 6.0, noise=0.0)
    span = (f"<Placemark><name>span</name><TimeSpan><begin>{_iso(a.t[0])}</begin><end>{_iso(a.t[-1])}</end>"
            f"</TimeSpan><LineString><coordinates>{_coords(a)}</coordinates></LineString></Placemark>")
    ext = (f'<Placemark><name>ext</name><ExtendedData><Data name="times"><value>'
           f'{" ".join(_iso(t) for t in a.t)}</value></Data></ExtendedData>'
           f"<LineString><coordinates>{_coords(a)}</coordinates></LineString></Placemark>")
    untimed = f"<Placemark><name>plain</name><LineString><coordinates>{_coords(a)}</coordinates></LineString></Placemark>"
    points = "".join(
        f"<Placemark><TimeStamp><when>{_iso(t)}</when></TimeStamp><Point><coordinates>{lo},{la}</coordinates></Point></Placemark>"
        for lo, la, t in zip(a.lon[:50], a.lat[:50], a.t[:50])
    )
    lone = '<Folder><name>poi</name><Placemark><Point><coordinates>14.4,46.0</coordinates></Point></Placemark></Folder>'
    text = (f'<kml xmlns="http://earth.google.com/kml/2.1"><Document>{span}{ext}{untimed}'
            f"<Folder><name>pts</name>{points}</Folder>{lone}</Document></kml>")
    got = {t.name: t for t in read_traces(_write(tmp_path, "v.kml", text))}
    assert set(got) == {"span", "ext", "plain", "pts"}
    assert got["span"].interpolated_times and got["span"].t[0] == pytest.approx(a.t[0], abs=1e-3)
    np.testing.assert_allclose(got["span"].t, a.t, atol=1.0)  # constant speed: spread by distance
    np.testing.assert_allclose(got["ext"].t, a.t, atol=1e-3)
    assert got["plain"].t is None
    assert len(got["pts"]) == 50 and np.all(np.diff(got["pts"].t) > 0)
    # no namespace at all also reads
    bare = f"<kml><Placemark><name>x</name><LineString><coordinates>{_coords(a)}</coordinates></LineString></Placemark></kml>"
    assert len(read_traces(_write(tmp_path, "bare.kml", bare))[0]) == len(a)


@pytest.mark.parametrize(
    "name,text,problem",
    [
        ("empty.gpx", "", "empty file"),
        ("blank.kml", "  \n ", "empty file"),
        ("garbage.gpx", "this is not xml <", "not well-formed XML"),
        ("trunc.gpx", '<gpx xmlns="http://www.topografix.com/GPX/1/1"><trk><trkseg><trkpt lat="1" lon="2">', "not well-formed XML"),
        ("other.xml", "<html><body/></html>", "neither GPX nor KML"),
        ("notrk.gpx", '<gpx xmlns="http://www.topografix.com/GPX/1/1"></gpx>', "no <trk> or <rte>"),
        ("wpt.gpx", '<gpx><wpt lat="1" lon="2"/><wpt lat="1" lon="3"/></gpx>', "only 2 waypoints"),
        ("emptyseg.gpx", "<gpx><trk><name>x</name><trkseg></trkseg><trkseg/></trk></gpx>", "no track points"),
        ("badlat.gpx", '<gpx><trk><trkseg><trkpt lat="north" lon="2"/></trkseg></trk></gpx>', "valid lat/lon"),
        ("range.gpx", '<gpx><trk><trkseg><trkpt lat="95" lon="2"/></trkseg></trk></gpx>', "out of range"),
        ("nopm.kml", '<kml xmlns="http://www.opengis.net/kml/2.2"><Document/></kml>', "no traces"),
        ("mismatch.kml", ('<kml xmlns:gx="http://www.google.com/kml/ext/2.2"><Placemark><gx:Track>'
                          "<when>2020-01-01T00:00:00Z</when><gx:coord>1 2 0</gx:coord><gx:coord>1 3 0</gx:coord>"
                          "</gx:Track></Placemark></kml>"), "1 <when> for 2 <gx:coord>"),
        ("coord.kml", "<kml><Placemark><LineString><coordinates>1,2 x,y</coordinates></LineString></Placemark></kml>",
         "bad coordinate tuple"),
    ],
)
def test_bad_files_give_one_line_errors(tmp_path: Path, name: str, text: str, problem: str) -> None:
    p = _write(tmp_path, name, text)
    with pytest.raises(InputError) as exc:
        read_traces(p)
    msg = str(exc.value)
    assert msg.startswith(f"{p}: ") and problem in msg and "\n" not in msg


def test_missing_file_and_bad_kmz(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="file not found"):
        read_traces(tmp_path / "nope.gpx")
    (tmp_path / "x.kmz").write_bytes(b"PK\x03\x04broken")
    with pytest.raises(InputError, match="KMZ"):
        read_traces(tmp_path / "x.kmz")


def test_timestamp_problems_are_reported_by_the_filter(tmp_path: Path) -> None:
    a = _drive([(X0 + 100, Y0 + 100), (X0 + 1500, Y0 + 100)], 8.0, name="ok")
    pts = [f'<trkpt lat="{la}" lon="{lo}">{f"<time>{_iso(t)}</time>" if i % 3 else ""}</trkpt>'
           for i, (lo, la, t) in enumerate(zip(a.lon, a.lat, a.t))]
    partial = f'<gpx><trk><name>partial</name><trkseg>{"".join(pts)}</trkseg></trk></gpx>'
    bad = partial.replace("<time>", "<time>garbage", 1).replace("<name>partial", "<name>unparseable")
    const = "".join(f'<trkpt lat="{la}" lon="{lo}"><time>2001-01-01T00:00:00Z</time></trkpt>' for lo, la in zip(a.lon, a.lat))
    back = "".join(f'<trkpt lat="{la}" lon="{lo}"><time>{_iso(t if i != 40 else t - 100)}</time></trkpt>'
                   for i, (lo, la, t) in enumerate(zip(a.lon, a.lat, a.t)))
    traces = (read_traces(_write(tmp_path, "p.gpx", partial)) + read_traces(_write(tmp_path, "u.gpx", bad))
              + read_traces(_write(tmp_path, "n.gpx", _gpx([Trace("f", "untimed", a.lon, a.lat, None)])))
              + read_traces(_write(tmp_path, "c.gpx", f"<gpx><trk><name>const</name><trkseg>{const}</trkseg></trk></gpx>"))
              + read_traces(_write(tmp_path, "b.gpx", f"<gpx><trk><name>back</name><trkseg>{back}</trkseg></trk></gpx>"))
              + [a])
    kept, dropped = filter_traces(traces, GRID)
    reasons = {d["name"]: d["reason"] for d in dropped}
    assert [k.name for k in kept] == ["ok"]
    assert "timestamps missing on" in reasons["partial"]
    assert "unparseable timestamp 'garbage" in reasons["unparseable"]
    assert reasons["untimed"] == "no timestamps"
    assert reasons["const"].startswith("broken timestamps: all")
    assert reasons["back"].startswith("broken timestamps: time goes back")


# ---------------------------------------------------------------------------------------------
# filter


def test_vehicle_kept_walking_dropped() -> None:
    car = _drive([(X0 + 100, Y0 + 100), (X0 + 1800, Y0 + 100), (X0 + 1800, Y0 + 1200)], 7.0, name="car", noise=3.0)
    walk = _drive([(X0 + 100, Y0 + 300), (X0 + 1500, Y0 + 300)], 1.3, name="walk", noise=3.0, seed=4)
    bike_slow = _drive([(X0 + 100, Y0 + 600), (X0 + 1500, Y0 + 600)], 1.9, name="slow", seed=5)
    kept, dropped = filter_traces([car, walk, bike_slow], GRID)
    assert [k.name for k in kept] == ["car"] and len(kept[0]) == len(car)
    reasons = {d["name"]: d["reason"] for d in dropped}
    assert set(reasons) == {"walk", "slow"} and all(r.startswith("walking speed") for r in reasons.values())
    # thresholds are configurable
    kept, _ = filter_traces([bike_slow], GRID, TraceFilterConfig(min_vehicle_speed=1.5))
    assert [k.name for k in kept] == ["slow"]


def test_stationary_stop_is_cut_out() -> None:
    tr = _drive([(X0 + 100, Y0 + 100), (X0 + 1700, Y0 + 100)], 8.0, stop_at=800.0, stop_s=120.0, noise=1.5)
    kept, dropped = filter_traces([tr], GRID)
    assert not dropped and len(kept) == 1
    k = kept[0]
    removed = len(tr) - len(k)
    assert 118 <= removed <= 121  # the 120 s stop minus the points where it arrived and left
    dts = np.diff(k.t)
    assert dts.max() >= 100  # the cut: the trace jumps over the stop's duration
    assert np.sum(dts > 1.5) == 1  # and nowhere else
    # a short pause is not a stop
    tr2 = _drive([(X0 + 100, Y0 + 100), (X0 + 1700, Y0 + 100)], 8.0, stop_at=800.0, stop_s=8.0, noise=1.5)
    assert len(filter_traces([tr2], GRID)[0][0]) == len(tr2)


def _stops_drive(waypoints: list[tuple[float, float]], speed: float, stops_at: list[float], stop_s: float,
                 noise: float = 1.5, seed: int = 0) -> Trace:
    """Like ``_drive``, with a stop of ``stop_s`` seconds at each distance in ``stops_at``."""
    rng = np.random.default_rng(seed)
    wp = np.asarray(waypoints, dtype=float)
    s = np.r_[0.0, np.cumsum(np.hypot(*np.diff(wp, axis=0).T))]
    dists, d, todo = [], 0.0, sorted(stops_at)
    while d <= s[-1]:
        dists.append(d)
        if todo and d >= todo[0]:
            dists.extend([d] * int(stop_s))
            todo.pop(0)
        d += speed
    dists = np.array(dists)
    x = np.interp(dists, s, wp[:, 0]) + rng.normal(0, noise, len(dists))
    y = np.interp(dists, s, wp[:, 1]) + rng.normal(0, noise, len(dists))
    lon, lat = to_wgs84(CRS, x, y)
    return Trace("van.gpx", "van", np.asarray(lon), np.asarray(lat), T0 + np.arange(len(dists), dtype=float))


def test_car_standing_most_of_its_time_is_kept() -> None:
    # A delivery van: 1.6 km at 8 m/s (200 s moving) and three stops of 150 s (450 s standing,
    # 69 % of its time). Standing is not walking: the median speed is over moving time only.
    van = _stops_drive([(X0 + 100, Y0 + 100), (X0 + 1700, Y0 + 100)], 8.0, [400.0, 900.0, 1300.0], 150.0)
    assert 3 * 150 / (van.t[-1] - van.t[0]) > 0.6
    kept, dropped = filter_traces([van], GRID)
    assert not dropped and len(kept) == 1
    assert 3 * 145 <= len(van) - len(kept[0]) <= 3 * 151  # the stops are cut out, the driving kept
    # the same van logged with GPS drift while standing (a few m/s jitter steps) is still a car
    drift = _stops_drive([(X0 + 100, Y0 + 100), (X0 + 1700, Y0 + 100)], 8.0, [400.0, 900.0, 1300.0], 150.0,
                         noise=3.0, seed=1)
    assert [k.name for k in filter_traces([drift], GRID)[0]] == ["van"]


def test_too_fast_for_a_ground_vehicle_is_dropped() -> None:
    plane = _drive([(X0 + 100, Y0 + 100), (X0 + 1900, Y0 + 1900)], 55.0, name="plane", noise=2.0)
    car = _drive([(X0 + 100, Y0 + 300), (X0 + 1900, Y0 + 300)], 30.0, name="fast car", noise=2.0)
    kept, dropped = filter_traces([plane, car], GRID)
    assert [k.name for k in kept] == ["fast car"]
    (d,) = dropped
    assert d["name"] == "plane" and d["reason"].startswith("too fast for a ground vehicle")
    assert "55." in d["reason"] or "54." in d["reason"]  # the measured median is reported
    kept, _ = filter_traces([plane], GRID, TraceFilterConfig(max_vehicle_speed=60.0))
    assert [k.name for k in kept] == ["plane"]


def test_scene_clipping_gaps_and_jumps() -> None:
    outside = _drive([(X0 - 5000, Y0 - 5000), (X0 - 3000, Y0 - 5000)], 8.0, name="far")
    crossing = _drive([(X0 - 800, Y0 + 1000), (X0 + 1000, Y0 + 1000)], 8.0, name="cross", noise=0.0)
    short = _drive([(X0 - 500, Y0 + 500), (X0 + 100, Y0 + 500)], 8.0, name="edge")
    kept, dropped = filter_traces([outside, crossing, short], GRID)
    reasons = {d["name"]: d["reason"] for d in dropped}
    assert reasons["far"] == "outside the scene" and reasons["edge"].startswith("too short in the scene")
    (k,) = kept
    x, _ = from_wgs84(CRS, k.lon, k.lat)
    left, _, right, _ = GRID.bounds
    assert x.min() >= left and x.max() < right and k.length_m == pytest.approx(1000.0, abs=10.0)
    # a 10-minute gap or a GPS jump splits the trace into pieces
    tr = _drive([(X0 + 100, Y0 + 100), (X0 + 1900, Y0 + 100)], 8.0, noise=0.0)
    tr.t = tr.t.copy()
    tr.t[100:] += 600.0
    tr.lon = tr.lon.copy()
    tr.lon[180] += 0.02  # ~1.5 km off for one fix
    kept, _ = filter_traces([tr], GRID)
    assert len(kept) == 3 and all(np.diff(k.t).max() < 60 for k in kept)
    assert all(np.abs(k.lon - tr.lon[180]).min() > 1e-3 for k in kept)  # the jumped fix is gone


def test_degenerate_traces_get_reasons() -> None:
    lon, lat = to_wgs84(CRS, np.array([X0 + 500, X0 + 1000, X0 + 1500]), np.full(3, Y0 + 500))
    gaps = Trace("f.gpx", "gaps", np.asarray(lon), np.asarray(lat), T0 + np.array([0.0, 1000.0, 2000.0]))
    lon, lat = to_wgs84(CRS, np.array([X0 + 500, X0 + 501, X0 + 502]), np.full(3, Y0 + 500))
    still = Trace("g.gpx", "still", np.asarray(lon), np.asarray(lat), T0 + np.array([0.0, 100.0, 200.0]))
    one = Trace("h.gpx", "one", np.asarray(lon[:1]), np.asarray(lat[:1]), T0 + np.zeros(1))
    kept, dropped = filter_traces([gaps, still, one], GRID)
    reasons = {d["name"]: d["reason"] for d in dropped}
    assert not kept and reasons["gaps"].startswith("no usable piece")
    assert reasons["still"].startswith("stationary") and reasons["one"] == "fewer than 2 timed points"


def test_activity_classification() -> None:
    # one recording split in two: a long walk, then 10 min later a short fast stretch -> walking
    walk = _drive([(X0 + 100, Y0 + 100), (X0 + 1200, Y0 + 100)], 1.2, name="walk", file="hike.gpx")
    ride = _drive([(X0 + 100, Y0 + 800), (X0 + 1200, Y0 + 800)], 6.0, name="ride", file="hike.gpx")
    ride.t = ride.t + (walk.t[-1] - ride.t[0]) + 600.0
    kept, dropped = filter_traces([walk, ride], GRID)
    assert not kept and {d["name"] for d in dropped} == {"walk", "ride"}
    kept, _ = filter_traces([walk, ride], GRID, TraceFilterConfig(classify_by="trace"))
    assert [k.name for k in kept] == ["ride"]
    # the same two hours apart, overlapping in time, or in different files: separate activities
    for shift, file in ((7200.0, "hike.gpx"), (-(walk.t[-1] - walk.t[0]) / 2 - 600.0, "hike.gpx"), (0.0, "car.gpx")):
        other = Trace(file, "ride", ride.lon, ride.lat, ride.t + shift)
        kept, dropped = filter_traces([walk, other], GRID)
        assert [k.name for k in kept] == ["ride"] and [d["name"] for d in dropped] == ["walk"], shift


# ---------------------------------------------------------------------------------------------
# trajectories


def test_augmented_lengths_and_geometry() -> None:
    long = _drive([(X0 + 50, Y0 + 50), (X0 + 1950, Y0 + 50), (X0 + 1950, Y0 + 1950), (X0 + 50, Y0 + 1950)], 8.0)
    mid = _drive([(X0 + 100, Y0 + 1000), (X0 + 900, Y0 + 1000)], 8.0, name="mid", seed=3)
    tiny = _drive([(X0 + 100, Y0 + 500), (X0 + 250, Y0 + 500)], 8.0, name="tiny")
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
    assert [t.id for t in again] == [t.id for t in trajs] and all(np.array_equal(a.xy, b.xy) for a, b in zip(again, trajs))
    with pytest.raises(ValueError):
        augment_trajectories(kept, GRID, rng, min_len_m=500, max_len_m=100)


def test_augmented_windows_are_goal_directed() -> None:
    # a closed square loop of 4 km: whole-loop windows end where they start and are redrawn
    loop = _drive([(X0 + 500, Y0 + 500), (X0 + 1500, Y0 + 500), (X0 + 1500, Y0 + 1500),
                   (X0 + 500, Y0 + 1500), (X0 + 500, Y0 + 510)], 8.0, name="loop")
    kept, _ = filter_traces([loop], GRID)
    trajs = augment_trajectories(kept, GRID, np.random.default_rng(0), min_directness=0.5)
    assert trajs, "windows along one or two sides are direct enough"
    for t in trajs:
        straight = float(np.hypot(*(t.xy[-1] - t.xy[0])))
        assert straight / t.length_m >= 0.5 - 1e-9
    # no window of a tight loop qualifies when every window closes on itself
    tight = _drive([(X0 + 500, Y0 + 500), (X0 + 600, Y0 + 500), (X0 + 600, Y0 + 600),
                    (X0 + 500, Y0 + 600), (X0 + 500, Y0 + 505)] * 1, 8.0, name="tight")
    kept_t, _ = filter_traces([tight], GRID, TraceFilterConfig(min_length_m=100.0))
    assert augment_trajectories(kept_t, GRID, np.random.default_rng(0), min_len_m=350.0,
                                min_directness=0.5) == []


def test_geojson_round_trip(tmp_path: Path) -> None:
    tr = _drive([(X0 + 50, Y0 + 50), (X0 + 1950, Y0 + 1950)], 8.0)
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


# ---------------------------------------------------------------------------------------------
# real samples


def _utm_grid_for(traces: list[Trace], res: float = 2.0) -> SceneGrid:
    lon = np.concatenate([t.lon for t in traces])
    lat = np.concatenate([t.lat for t in traces])
    crs = utm_crs_for(float(np.mean(lon)), float(np.mean(lat)))
    x, y = from_wgs84(crs, lon, lat)
    return SceneGrid.from_bounds(crs, x.min() - 100, y.min() - 100, x.max() + 100, y.max() + 100, res)


@pytest.mark.real
def test_real_gpx_car_kept_hikes_dropped(real_data: Path) -> None:
    gpx = real_data / "gpx"
    car = read_traces(gpx / "around-visnjan-with-car.gpx")
    grid = _utm_grid_for(car)
    assert grid.crs.to_epsg() == 32633
    kept, dropped = filter_traces(car, grid)
    assert not dropped and len(kept) == 1 and kept[0].length_m > 2500
    trajs = augment_trajectories(kept, grid, np.random.default_rng(0))
    assert trajs and all(200 - 1e-6 <= t.length_m <= 1500 + 1e-6 for t in trajs)
    for hike in ("cerknicko-jezero.gpx", "korita-zbevnica.gpx"):
        traces = read_traces(gpx / hike)
        kept, dropped = filter_traces(traces, _utm_grid_for(traces))
        assert not kept, hike
        assert any(d["reason"].startswith("walking speed") for d in dropped), hike
        assert all(d["reason"].startswith(("walking speed", "no timestamps")) for d in dropped), dropped


@pytest.mark.real
def test_real_gpx_malformed(real_data: Path) -> None:
    gpx = real_data / "gpx"
    for name, problem in [("no_trk.gpx", "no <trk> or <rte>"), ("no_trkpt.gpx", "no track points")]:
        with pytest.raises(InputError, match=problem) as exc:
            read_traces(gpx / name)
        assert name in str(exc.value)
    # documented handling: a planned route without times and untimed tracks are read but rejected
    cases = {
        "test-only-wpt.gpx": "no timestamps",
        "cerknicko-without-times.gpx": "no timestamps",
        "Mojstrovka.gpx": "broken timestamps: all 184 points within",
    }
    for name, reason in cases.items():
        traces = read_traces(gpx / name)
        kept, dropped = filter_traces(traces, _utm_grid_for(traces))
        assert not kept and dropped, name
        assert any(d["reason"].startswith(reason) for d in dropped), (name, dropped)
    # the empty second segment is skipped; the 86 m first one is read (and too short to keep)
    traces = read_traces(gpx / "track-with-empty-segment.gpx")
    assert len(traces) == 1 and len(traces[0]) == 9
    kept, dropped = filter_traces(traces, _utm_grid_for(traces))
    assert not kept and dropped[0]["reason"].startswith("too short")


@pytest.mark.real
def test_real_gpx_as_kml_filters_the_same(real_data: Path, tmp_path: Path) -> None:
    """The car drive re-encoded as KML gx:Track filters the same as the GPX."""
    car = read_traces(real_data / "gpx" / "around-visnjan-with-car.gpx")
    kml = read_traces(_write(tmp_path, "car.kml", _kml_gx_track(car)))
    grid = _utm_grid_for(car)
    a, b = filter_traces(car, grid)[0], filter_traces(kml, grid)[0]
    assert len(a) == len(b) == 1 and len(a[0]) == len(b[0])
    np.testing.assert_allclose(a[0].lon, b[0].lon, atol=1e-8)
