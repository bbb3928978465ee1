"""GPS traces from GPX and KML/KMZ files: ``read_traces`` gives one ``Trace`` per track.

One ``Trace`` per GPX track segment / route, per KML ``gx:Track``, per KML ``LineString`` and per
run of timed KML ``Point`` placemarks in one folder:

- GPX 1.0 and 1.1 (``trk/trkseg/trkpt`` and ``rte/rtept``, ``<time>`` per point) and KML/KMZ
  (``gx:Track`` with ``when``/``gx:coord``; ``LineString`` with per-vertex times in ExtendedData
  (``Data``/``gx:SimpleArrayData`` named time/times/when/timestamps), or with a ``TimeSpan``, whose
  times are spread over the line by distance, i.e. constant speed); namespaces are matched by
  local name, so KML 2.0-2.3 and files without a namespace all read.
- A file that cannot hold a trace raises ``InputError("<file>: <problem>")``: empty file, not XML,
  neither GPX nor KML, no track or route (e.g. only waypoints), no track points (only empty
  segments), a point without valid lat/lon. Empty segments beside non-empty ones are skipped.
- Timestamps are the documented soft case: a trace whose points carry no time gets ``t=None``; a
  trace with some missing or unparseable times keeps NaN there and a ``time_issue``. Such traces
  are returned, and ``trace_filter.filter_traces`` rejects them for training labels with the
  reason (a trace without time cannot be speed-filtered, so walking and stops cannot be told
  from driving).
"""

from __future__ import annotations

import calendar
import math
import re
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from lxml import etree
from pyproj import Geod

from lightning_trav import InputError

_GEOD = Geod(ellps="WGS84")


@dataclass
class Trace:
    """One GPS trace: WGS84 positions and, when the file has them, times in seconds since epoch."""

    file: str
    name: str
    lon: np.ndarray  # float64 (N,)
    lat: np.ndarray  # float64 (N,)
    t: np.ndarray | None = None  # float64 (N,) s since 1970-01-01 UTC, NaN where missing
    time_issue: str | None = None  # set by the reader: why the timestamps cannot be trusted
    interpolated_times: bool = False  # times spread from a TimeSpan (no stops detectable)

    def __len__(self) -> int:
        return len(self.lon)

    @property
    def length_m(self) -> float:
        """Geodesic length in metres."""
        return float(step_lengths(self.lon, self.lat).sum())


def geodesic_distance(lon1: np.ndarray, lat1: np.ndarray, lon2: np.ndarray, lat2: np.ndarray) -> np.ndarray:
    """WGS84 geodesic distances (m) between two arrays of points."""
    return np.asarray(_GEOD.inv(lon1, lat1, lon2, lat2)[2], dtype=np.float64)


def step_lengths(lon: np.ndarray, lat: np.ndarray) -> np.ndarray:
    """Geodesic distances (m) between consecutive points."""
    if len(lon) < 2:
        return np.zeros(0)
    return geodesic_distance(lon[:-1], lat[:-1], lon[1:], lat[1:])


# ---------------------------------------------------------------------------------------------
# timestamps

_ISO = re.compile(
    r"^\s*([+-]?\d{4,})-(\d{2})(?:-(\d{2}))?"
    r"(?:[T ](\d{2}):(\d{2})(?::(\d{2})([.,]\d+)?)?)?"
    r"\s*(Z|[+-]\d{2}(?::?\d{2})?)?\s*$"
)


def parse_time(text: str) -> float:
    """Seconds since epoch of an ISO 8601 / xsd:dateTime string (no zone = UTC); ValueError if not one."""
    m = _ISO.match(text or "")
    if not m:
        raise ValueError(f"not an ISO 8601 time: {text!r}")
    year, month, day, hh, mm, ss, frac, tz = m.groups()
    parts = (int(year), int(month), int(day or 1), int(hh or 0), int(mm or 0), int(ss or 0))
    if not (1 <= parts[1] <= 12 and 1 <= parts[2] <= 31 and parts[3] <= 24 and parts[4] < 60 and parts[5] <= 60):
        raise ValueError(f"not an ISO 8601 time: {text!r}")
    secs = float(calendar.timegm(parts + (0, 0, 0)))
    if frac:
        secs += float("0." + frac[1:])
    if tz and tz != "Z":
        sign = -1.0 if tz[0] == "-" else 1.0
        digits = tz[1:].replace(":", "")
        offset = int(digits[:2]) * 3600 + (int(digits[2:4]) * 60 if len(digits) > 2 else 0)
        secs -= sign * offset
    return secs


def _times(texts: Sequence[str | None]) -> tuple[np.ndarray | None, str | None]:
    """Parsed times (NaN where missing/unparseable) and a one-line issue, or (None, None) if untimed."""
    n = len(texts)
    if n == 0 or all(t is None or not t.strip() for t in texts):
        return None, None
    t = np.full(n, np.nan)
    bad: tuple[int, str] | None = None
    for i, s in enumerate(texts):
        if s is None or not s.strip():
            continue
        try:
            t[i] = parse_time(s)
        except ValueError:
            bad = bad or (i, s.strip())
    issue = None
    missing = int(np.isnan(t).sum())
    if bad is not None:
        issue = f"unparseable timestamp {bad[1][:40]!r} at point {bad[0]}"
    elif missing:
        issue = f"timestamps missing on {missing} of {n} points"
    return t, issue


# ---------------------------------------------------------------------------------------------
# XML helpers (namespace-agnostic)


def _local(el: Any) -> str:
    tag = el.tag
    if not isinstance(tag, str):
        return ""
    return tag.rsplit("}", 1)[-1]


def _kids(el: Any, name: str) -> list:
    return [c for c in el if _local(c) == name]


def _kid(el: Any, name: str) -> Any | None:
    for c in el:
        if _local(c) == name:
            return c
    return None


def _kid_text(el: Any, name: str) -> str | None:
    c = _kid(el, name)
    return None if c is None or c.text is None else c.text.strip()


def _descendants(el: Any, name: str) -> list:
    return [c for c in el.iter() if _local(c) == name]


def _parse_xml(path: Path) -> Any:
    """Root element of an XML (or KMZ) file, with one-line errors for empty or non-XML files."""
    if not path.exists():
        raise InputError(f"{path}: file not found")
    data = path.read_bytes()
    if path.suffix.lower() == ".kmz" or data[:2] == b"PK":
        try:
            with zipfile.ZipFile(path) as zf:
                names = [n for n in zf.namelist() if n.lower().endswith(".kml")]
                if not names:
                    raise InputError(f"{path}: KMZ archive holds no .kml file")
                data = zf.read("doc.kml" if "doc.kml" in names else names[0])
        except zipfile.BadZipFile as exc:
            raise InputError(f"{path}: not a readable KMZ archive ({exc})") from None
    if not data.strip():
        raise InputError(f"{path}: empty file")
    parser = etree.XMLParser(resolve_entities=False, no_network=True, huge_tree=True, remove_comments=True)
    try:
        return etree.fromstring(data, parser)
    except etree.XMLSyntaxError as exc:
        msg = str(exc).splitlines()[0] if str(exc) else "syntax error"
        raise InputError(f"{path}: not well-formed XML ({msg})") from None


def _latlon(path: Path, el: Any, what: str) -> tuple[float, float]:
    """(lon, lat) from a GPX point's attributes, validated."""
    try:
        lat, lon = float(el.get("lat")), float(el.get("lon"))
    except (TypeError, ValueError):
        raise InputError(
            f"{path}: {what} without a valid lat/lon (lat={el.get('lat')!r}, lon={el.get('lon')!r})"
        ) from None
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0) or not (math.isfinite(lat) and math.isfinite(lon)):
        raise InputError(f"{path}: {what} with lat/lon out of range ({lat}, {lon})")
    return lon, lat


# ---------------------------------------------------------------------------------------------
# GPX


def _read_gpx(path: Path, root: Any) -> list[Trace]:
    traces: list[Trace] = []
    trks, rtes = _kids(root, "trk"), _kids(root, "rte")
    if not trks and not rtes:
        n_wpt = len(_kids(root, "wpt"))
        extra = f" (only {n_wpt} waypoints, which are not a path)" if n_wpt else ""
        raise InputError(f"{path}: no <trk> or <rte> in the GPX file{extra}")
    n_segments = 0
    for i, trk in enumerate(trks):
        name = _kid_text(trk, "name") or f"track {i}"
        segs = _kids(trk, "trkseg")
        n_segments += len(segs)
        nonempty = [s for s in segs if _kids(s, "trkpt")]
        for j, seg in enumerate(nonempty):
            pts = _kids(seg, "trkpt")
            seg_name = name if len(nonempty) == 1 else f"{name} /{j}"
            traces.append(_gpx_trace(path, pts, seg_name, f"trkpt in track {name!r}"))
    for i, rte in enumerate(rtes):
        pts = _kids(rte, "rtept")
        if pts:
            name = _kid_text(rte, "name") or f"route {i}"
            traces.append(_gpx_trace(path, pts, name, f"rtept in route {name!r}"))
    if not traces:
        what = f"{len(trks)} <trk> with {n_segments} empty <trkseg>" if trks else "only empty <rte>"
        raise InputError(f"{path}: no track points ({what})")
    return traces


def _gpx_trace(path: Path, pts: list, name: str, what: str) -> Trace:
    ll = np.array([_latlon(path, p, what) for p in pts], dtype=np.float64)
    t, issue = _times([_kid_text(p, "time") for p in pts])
    return Trace(str(path), name, ll[:, 0], ll[:, 1], t, issue)


# ---------------------------------------------------------------------------------------------
# KML

_TIME_ARRAY_NAMES = {"time", "times", "when", "timestamp", "timestamps"}


def _kml_coords(path: Path, text: str | None, where: str) -> np.ndarray:
    """(N, 2) lon/lat from a KML <coordinates> text ("lon,lat[,alt] ...")."""
    out = []
    for tup in (text or "").split():
        parts = tup.split(",")
        try:
            lon, lat = float(parts[0]), float(parts[1])
        except (IndexError, ValueError):
            raise InputError(f"{path}: {where}: bad coordinate tuple {tup[:40]!r}") from None
        out.append((lon, lat))
    arr = np.array(out, dtype=np.float64).reshape(-1, 2)
    _check_lonlat(path, arr, where)
    return arr


def _check_lonlat(path: Path, arr: np.ndarray, where: str) -> None:
    bad = ~(np.isfinite(arr).all(axis=1) & (np.abs(arr[:, 0]) <= 180) & (np.abs(arr[:, 1]) <= 90))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InputError(f"{path}: {where}: lon/lat out of range at point {i} ({arr[i, 0]}, {arr[i, 1]})")


def _gx_track(path: Path, trk: Any, name: str) -> Trace | None:
    whens = [c.text for c in trk if _local(c) == "when"]
    coords = [c.text for c in trk if _local(c) == "coord"]
    if not coords:
        return None
    if whens and len(whens) != len(coords):
        raise InputError(f"{path}: placemark {name!r}: gx:Track has {len(whens)} <when> for {len(coords)} <gx:coord>")
    ll = []
    for i, c in enumerate(coords):
        parts = (c or "").split()
        try:
            ll.append((float(parts[0]), float(parts[1])))
        except (IndexError, ValueError):
            raise InputError(f"{path}: placemark {name!r}: bad gx:coord {c!r} at point {i}") from None
    arr = np.array(ll, dtype=np.float64)
    _check_lonlat(path, arr, f"placemark {name!r}")
    t, issue = _times(whens)
    return Trace(str(path), name, arr[:, 0], arr[:, 1], t, issue)


def _extended_times(pm: Any) -> list[str] | None:
    """Per-vertex times stored in a placemark's ExtendedData, if any."""
    for el in pm.iter():
        ln = _local(el)
        if ln == "SimpleArrayData" and (el.get("name") or "").lower() in _TIME_ARRAY_NAMES:
            return [v.text for v in el if _local(v) == "value"]
        if ln == "Data" and (el.get("name") or "").lower() in _TIME_ARRAY_NAMES:
            val = _kid_text(el, "value")
            if val:
                return val.replace(",", " ").split()
    return None


def _placemark_time(pm: Any) -> tuple[str | None, str | None, str | None]:
    """(TimeStamp when, TimeSpan begin, TimeSpan end) of a placemark."""
    ts, span = _kid(pm, "TimeStamp"), _kid(pm, "TimeSpan")
    when = _kid_text(ts, "when") if ts is not None else None
    begin = _kid_text(span, "begin") if span is not None else None
    end = _kid_text(span, "end") if span is not None else None
    return when, begin, end


def _line_trace(path: Path, pm: Any, line: Any, name: str) -> Trace | None:
    arr = _kml_coords(path, _kid_text(line, "coordinates"), f"placemark {name!r}")
    if len(arr) == 0:
        return None
    trace = Trace(str(path), name, arr[:, 0], arr[:, 1], None)
    ext = _extended_times(pm)
    if ext is not None:
        if len(ext) != len(arr):
            raise InputError(f"{path}: placemark {name!r}: {len(ext)} times for {len(arr)} LineString vertices")
        trace.t, trace.time_issue = _times(ext)
        return trace
    _, begin, end = _placemark_time(pm)
    if begin and end:
        try:
            t0, t1 = parse_time(begin), parse_time(end)
        except ValueError as exc:
            trace.t, trace.time_issue = np.full(len(arr), np.nan), str(exc)
            return trace
        s = np.r_[0.0, np.cumsum(step_lengths(arr[:, 0], arr[:, 1]))]
        frac = s / s[-1] if s[-1] > 0 else np.linspace(0, 1, len(s))
        trace.t = t0 + frac * (t1 - t0)
        trace.interpolated_times = True
    return trace


def _read_kml(path: Path, root: Any) -> list[Trace]:
    traces: list[Trace] = []
    point_runs: dict[int, tuple[str, list]] = {}  # parent id -> (name, [(lon, lat, when)])
    placemarks = _descendants(root, "Placemark")
    for k, pm in enumerate(placemarks):
        name = _kid_text(pm, "name") or f"placemark {k}"
        found = False
        for trk in _descendants(pm, "Track"):
            tr = _gx_track(path, trk, name)
            if tr is not None:
                traces.append(tr)
                found = True
        for line in _descendants(pm, "LineString"):
            tr = _line_trace(path, pm, line, name)
            if tr is not None:
                traces.append(tr)
                found = True
        if found:
            continue
        points = _descendants(pm, "Point")
        if points:
            arr = _kml_coords(path, _kid_text(points[0], "coordinates"), f"placemark {name!r}")
            if len(arr):
                when, begin, _ = _placemark_time(pm)
                parent = pm.getparent()
                key = id(parent)
                if key not in point_runs:
                    pname = (_kid_text(parent, "name") if parent is not None else None) or path.stem
                    point_runs[key] = (pname, [])
                point_runs[key][1].append((arr[0, 0], arr[0, 1], when or begin))
    for pname, pts in point_runs.values():
        if len(pts) < 2:
            continue  # a lone placemark is a point of interest, not a trace
        t, issue = _times([p[2] for p in pts])
        lon = np.array([p[0] for p in pts])
        lat = np.array([p[1] for p in pts])
        traces.append(Trace(str(path), pname, lon, lat, t, issue))
    if not traces:
        raise InputError(
            f"{path}: no traces in the KML file (no gx:Track, LineString or series of Point placemarks"
            f" among {len(placemarks)} placemarks)"
        )
    return traces


def read_traces(path: str | Path) -> list[Trace]:
    """All traces of a GPX or KML/KMZ file (format from the root element); InputError if it holds none."""
    path = Path(path)
    root = _parse_xml(path)
    kind = _local(root)
    if kind == "gpx":
        return _read_gpx(path, root)
    if kind == "kml" or kind in ("Document", "Folder", "Placemark"):
        return _read_kml(path, root)
    raise InputError(f"{path}: neither GPX nor KML (root element <{kind}>)")

