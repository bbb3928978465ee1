"""GPS trace readers: GPX/KML/KMZ, times, one-line errors for bad files, real samples."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest

from lightning_trav import InputError
from lightning_trav.data.raw.traces import (
    Trace,
    filter_traces,
    parse_time,
    read_traces,
)
from tests.helpers.gps_traces import (
    GRID,
    X0,
    Y0,
    drive,
    gpx_text,
    iso,
    kml_coords,
    kml_gx_track,
    utm_grid_for,
    write_text,
)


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
    a = drive([(X0 + 100, Y0 + 100), (X0 + 900, Y0 + 100)], 8.0, name="a")
    b = drive([(X0 + 100, Y0 + 500), (X0 + 100, Y0 + 1500)], 8.0, name="b", seed=1)
    p = write_text(tmp_path, "two.gpx", gpx_text([a, b], version))
    got = read_traces(p)
    assert [t.name for t in got] == ["a", "b"]
    np.testing.assert_allclose(got[0].lon, a.lon, atol=1e-8)
    np.testing.assert_allclose(got[1].lat, b.lat, atol=1e-8)
    np.testing.assert_allclose(got[0].t, a.t, atol=1e-3)
    assert got[0].file == got[1].file == str(p)


def test_gpx_multiple_segments_and_route(tmp_path: Path) -> None:
    a = drive([(X0, Y0), (X0 + 300, Y0)], 8.0)
    seg = "".join(f'<trkpt lat="{la}" lon="{lo}"><time>{iso(t)}</time></trkpt>' for lo, la, t in zip(a.lon, a.lat, a.t))
    text = (f'<gpx xmlns="http://www.topografix.com/GPX/1/1" version="1.1"><trk><name>log</name>'
            f"<trkseg>{seg}</trkseg><trkseg></trkseg><trkseg>{seg}</trkseg></trk></gpx>")
    got = read_traces(write_text(tmp_path, "segs.gpx", text))
    assert [t.name for t in got] == ["log /0", "log /1"] and len(got[0]) == len(a)
    rte = read_traces(write_text(tmp_path, "rte.gpx", gpx_text([a], route=True)))
    assert len(rte) == 1 and len(rte[0]) == len(a) and rte[0].t is not None


def test_kml_gx_track_and_kmz(tmp_path: Path) -> None:
    a = drive([(X0, Y0), (X0 + 500, Y0 + 500)], 8.0, name="first")
    b = drive([(X0, Y0 + 900), (X0 + 700, Y0 + 900)], 9.0, name="second", seed=2)
    text = kml_gx_track([a, b])
    got = read_traces(write_text(tmp_path, "s.kml", text))
    assert [t.name for t in got] == ["first", "second"]
    np.testing.assert_allclose(got[1].lon, b.lon, atol=1e-8)
    np.testing.assert_allclose(got[1].t, b.t, atol=1e-3)
    kmz = tmp_path / "s.kmz"
    with zipfile.ZipFile(kmz, "w") as zf:
        zf.writestr("doc.kml", text)
    assert [len(t) for t in read_traces(kmz)] == [len(a), len(b)]


def test_kml_linestring_variants_and_point_series(tmp_path: Path) -> None:
    a = drive([(X0, Y0), (X0 + 600, Y0)], 6.0, noise=0.0)
    span = (f"<Placemark><name>span</name><TimeSpan><begin>{iso(a.t[0])}</begin><end>{iso(a.t[-1])}</end>"
            f"</TimeSpan><LineString><coordinates>{kml_coords(a)}</coordinates></LineString></Placemark>")
    ext = (f'<Placemark><name>ext</name><ExtendedData><Data name="times"><value>'
           f'{" ".join(iso(t) for t in a.t)}</value></Data></ExtendedData>'
           f"<LineString><coordinates>{kml_coords(a)}</coordinates></LineString></Placemark>")
    line = f"<LineString><coordinates>{kml_coords(a)}</coordinates></LineString>"
    untimed = f"<Placemark><name>plain</name>{line}</Placemark>"
    points = "".join(
        f"<Placemark><TimeStamp><when>{iso(t)}</when></TimeStamp><Point><coordinates>{lo},{la}</coordinates></Point></Placemark>"
        for lo, la, t in zip(a.lon[:50], a.lat[:50], a.t[:50])
    )
    lone = '<Folder><name>poi</name><Placemark><Point><coordinates>14.4,46.0</coordinates></Point></Placemark></Folder>'
    text = (f'<kml xmlns="http://earth.google.com/kml/2.1"><Document>{span}{ext}{untimed}'
            f"<Folder><name>pts</name>{points}</Folder>{lone}</Document></kml>")
    got = {t.name: t for t in read_traces(write_text(tmp_path, "v.kml", text))}
    assert set(got) == {"span", "ext", "plain", "pts"}
    assert got["span"].interpolated_times and got["span"].t[0] == pytest.approx(a.t[0], abs=1e-3)
    np.testing.assert_allclose(got["span"].t, a.t, atol=1.0)  # constant speed: spread by distance
    np.testing.assert_allclose(got["ext"].t, a.t, atol=1e-3)
    assert got["plain"].t is None
    assert len(got["pts"]) == 50 and np.all(np.diff(got["pts"].t) > 0)
    # no namespace at all also reads
    bare = f"<kml><Placemark><name>x</name>{line}</Placemark></kml>"
    assert len(read_traces(write_text(tmp_path, "bare.kml", bare))[0]) == len(a)


@pytest.mark.parametrize(
    "name,text,problem",
    [
        ("empty.gpx", "", "empty file"),
        ("blank.kml", "  \n ", "empty file"),
        ("garbage.gpx", "this is not xml <", "not well-formed XML"),
        ("trunc.gpx", '<gpx xmlns="http://www.topografix.com/GPX/1/1"><trk><trkseg><trkpt lat="1" lon="2">',
         "not well-formed XML"),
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
    p = write_text(tmp_path, name, text)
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
    a = drive([(X0 + 100, Y0 + 100), (X0 + 1500, Y0 + 100)], 8.0, name="ok")
    pts = [f'<trkpt lat="{la}" lon="{lo}">{f"<time>{iso(t)}</time>" if i % 3 else ""}</trkpt>'
           for i, (lo, la, t) in enumerate(zip(a.lon, a.lat, a.t))]
    partial = f'<gpx><trk><name>partial</name><trkseg>{"".join(pts)}</trkseg></trk></gpx>'
    bad = partial.replace("<time>", "<time>garbage", 1).replace("<name>partial", "<name>unparseable")
    const = "".join(f'<trkpt lat="{la}" lon="{lo}"><time>2001-01-01T00:00:00Z</time></trkpt>'
                    for lo, la in zip(a.lon, a.lat))
    back = "".join(f'<trkpt lat="{la}" lon="{lo}"><time>{iso(t if i != 40 else t - 100)}</time></trkpt>'
                   for i, (lo, la, t) in enumerate(zip(a.lon, a.lat, a.t)))
    def track(name: str, pts: str) -> str:
        return f"<gpx><trk><name>{name}</name><trkseg>{pts}</trkseg></trk></gpx>"

    traces = (read_traces(write_text(tmp_path, "p.gpx", partial)) + read_traces(write_text(tmp_path, "u.gpx", bad))
              + read_traces(write_text(tmp_path, "n.gpx", gpx_text([Trace("f", "untimed", a.lon, a.lat, None)])))
              + read_traces(write_text(tmp_path, "c.gpx", track("const", const)))
              + read_traces(write_text(tmp_path, "b.gpx", track("back", back)))
              + [a])
    kept, dropped = filter_traces(traces, GRID)
    reasons = {d["name"]: d["reason"] for d in dropped}
    assert [k.name for k in kept] == ["ok"]
    assert "timestamps missing on" in reasons["partial"]
    assert "unparseable timestamp 'garbage" in reasons["unparseable"]
    assert reasons["untimed"] == "no timestamps"
    assert reasons["const"].startswith("broken timestamps: all")
    assert reasons["back"].startswith("broken timestamps: time goes back")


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
        kept, dropped = filter_traces(traces, utm_grid_for(traces))
        assert not kept and dropped, name
        assert any(d["reason"].startswith(reason) for d in dropped), (name, dropped)
    # the empty second segment is skipped; the 86 m first one is read (and too short to keep)
    traces = read_traces(gpx / "track-with-empty-segment.gpx")
    assert len(traces) == 1 and len(traces[0]) == 9
    kept, dropped = filter_traces(traces, utm_grid_for(traces))
    assert not kept and dropped[0]["reason"].startswith("too short")


@pytest.mark.real
def test_real_gpx_as_kml_filters_the_same(real_data: Path, tmp_path: Path) -> None:
    """The car drive re-encoded as KML gx:Track filters the same as the GPX."""
    car = read_traces(real_data / "gpx" / "around-visnjan-with-car.gpx")
    kml = read_traces(write_text(tmp_path, "car.kml", kml_gx_track(car)))
    grid = utm_grid_for(car)
    a, b = filter_traces(car, grid)[0], filter_traces(kml, grid)[0]
    assert len(a) == len(b) == 1 and len(a[0]) == len(b[0])
    np.testing.assert_allclose(a[0].lon, b[0].lon, atol=1e-8)
