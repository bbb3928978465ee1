"""Synthetic GPS traces for the trace tests: drives along waypoints, and as GPX / KML text."""

from __future__ import annotations

from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from lightning_trav.data.raw.traces import Trace
from lightning_trav.geo.crs import from_wgs84, to_wgs84, utm_crs_for
from lightning_trav.geo.grid import SceneGrid

CRS = "EPSG:32633"
X0, Y0 = 450_000.0, 5_100_000.0  # about 14.4 E, 46.0 N
GRID = SceneGrid.from_bounds(CRS, X0, Y0, X0 + 2000.0, Y0 + 2000.0, 2.0)
T0 = 1_600_000_000.0


def iso(t: float) -> str:
    """ISO 8601 UTC time with microseconds of seconds since the epoch."""
    return datetime.fromtimestamp(t, tz=UTC).strftime("%Y-%m-%dT%H:%M:%S.%fZ")


def drive(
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


def gpx_text(traces: list[Trace], version: str = "1.1", route: bool = False) -> str:
    """A GPX file (1.0 or 1.1) with each trace as a track (or a route), times where the trace has them."""
    ns = "http://www.topografix.com/GPX/1/1" if version == "1.1" else "http://www.topografix.com/GPX/1/0"
    body = []
    for tr in traces:
        pts = "".join(
            f'<{"rtept" if route else "trkpt"} lat="{la:.8f}" lon="{lo:.8f}"><ele>100</ele>'
            + (f"<time>{iso(t)}</time>" if tr.t is not None else "")
            + f'</{"rtept" if route else "trkpt"}>'
            for lo, la, t in zip(tr.lon, tr.lat, tr.t if tr.t is not None else [None] * len(tr))
        )
        if route:
            body.append(f"<rte><name>{tr.name}</name>{pts}</rte>")
        else:
            body.append(f"<trk><name>{tr.name}</name><trkseg>{pts}</trkseg></trk>")
    head = f'<?xml version="1.0" encoding="UTF-8"?>\n<gpx version="{version}" creator="test" xmlns="{ns}">'
    return f'{head}{"".join(body)}</gpx>'


def kml_gx_track(traces: list[Trace]) -> str:
    """A KML 2.2 file with each trace as a timed gx:Track placemark."""
    pms = []
    for tr in traces:
        whens = "".join(f"<when>{iso(t)}</when>" for t in tr.t)
        coords = "".join(f"<gx:coord>{lo:.8f} {la:.8f} 100</gx:coord>" for lo, la in zip(tr.lon, tr.lat))
        pms.append(f"<Placemark><name>{tr.name}</name><gx:Track>{whens}{coords}</gx:Track></Placemark>")
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n<kml xmlns="http://www.opengis.net/kml/2.2" '
        f'xmlns:gx="http://www.google.com/kml/ext/2.2"><Document>{"".join(pms)}</Document></kml>'
    )


def kml_coords(tr: Trace) -> str:
    """A KML <coordinates> text of a trace's points."""
    return " ".join(f"{lo:.8f},{la:.8f},100" for lo, la in zip(tr.lon, tr.lat))


def write_text(tmp_path: Path, name: str, text: str) -> Path:
    """``text`` written to ``tmp_path / name``."""
    p = tmp_path / name
    p.write_text(text)
    return p


def utm_grid_for(traces: list[Trace], res: float = 2.0) -> SceneGrid:
    """A grid in the UTM zone of the traces, 100 m beyond their extent."""
    lon = np.concatenate([t.lon for t in traces])
    lat = np.concatenate([t.lat for t in traces])
    crs = utm_crs_for(float(np.mean(lon)), float(np.mean(lat)))
    x, y = from_wgs84(crs, lon, lat)
    return SceneGrid.from_bounds(crs, x.min() - 100, y.min() - 100, x.max() + 100, y.max() + 100, res)
