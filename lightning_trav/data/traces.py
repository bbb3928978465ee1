"""GPS traces of human driving: KML/GPX readers, the vehicle-speed filter, trajectory augmentation.

Reading (``read_traces``) -- one ``Trace`` per GPX track segment / route, per KML ``gx:Track``,
per KML ``LineString`` and per run of timed KML ``Point`` placemarks in one folder:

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
  are returned, and ``filter_traces`` rejects them for training labels with the reason (a trace
  without time cannot be speed-filtered, so walking and stops cannot be told from driving).
  Timestamps that go backwards or all fall within one second (e.g. a device that logs a
  constant date) are rejected there too, as "broken timestamps".

Filtering (``filter_traces``; thresholds in ``TraceFilterConfig``, defaults given here):

1. duplicate-time points merged; the trace split at time gaps (> 120 s) and at GPS jumps (a step
   implying > 70 m/s);
2. stops cut out: at least 20 s within 10 m of one place (slower than 0.5 m/s; stay-point
   detection, robust to GPS jitter), keeping the points where the vehicle arrived and left;
3. each *activity* classified as a whole by its time-weighted median moving speed (speed over a
   10 s window; stops and points slower than 0.5 m/s left out, so standing is never walking): below 2.0 m/s (7.2 km/h) it is walking, above 40 m/s not a ground vehicle. An
   activity is the traces of one file that follow each other with gaps under 30 min -- one outing
   that a logger split into tracks (Garmin "ACTIVE LOG #2", ...); traces that overlap in time or
   lie hours apart (other drivers, other days) are separate. So a walk's short fast stretch (a
   lift, a ride back) is not taken as driving; ``classify_by="trace"`` judges each trace alone;
4. clipped to the scene footprint: in-scene pieces of >= 200 m are kept, the rest reported.

Every trace that yields nothing is returned in ``dropped`` as {"file", "name", "reason"}.
"""

from __future__ import annotations

import calendar
import itertools
import math
import re
import zipfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from lxml import etree
from pyproj import Geod

from lightning_trav import InputError
from lightning_trav.geo.crs import linear_unit_to_metres, transformer
from lightning_trav.geo.grid import SceneGrid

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
        return float(_step_lengths(self.lon, self.lat).sum())


def _step_lengths(lon: np.ndarray, lat: np.ndarray) -> np.ndarray:
    """Geodesic distances (m) between consecutive points."""
    if len(lon) < 2:
        return np.zeros(0)
    return np.asarray(_GEOD.inv(lon[:-1], lat[:-1], lon[1:], lat[1:])[2], dtype=np.float64)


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
        s = np.r_[0.0, np.cumsum(_step_lengths(arr[:, 0], arr[:, 1]))]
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


# ---------------------------------------------------------------------------------------------
# filtering


@dataclass
class TraceFilterConfig:
    """Thresholds of the vehicle-trace filter (SI units: m, s, m/s)."""

    min_vehicle_speed: float = 2.0  # activity median moving speed below this: walking (7.2 km/h)
    max_vehicle_speed: float = 40.0  # activity median above this: not a ground vehicle (144 km/h)
    activity_gap_s: float = 1800.0  # traces of one file chained by gaps shorter than this: one outing
    stationary_speed: float = 0.5  # windowed speed below this is not moving (left out of the median)
    stationary_min_s: float = 20.0  # a stop: at least this long ...
    stop_radius_m: float = 10.0  # ... within this distance of where it began (GPS jitter included)
    speed_window_s: float = 10.0  # speed at a point = displacement over this window / its time
    max_jump_speed: float = 70.0  # a step implying more than this is a GPS jump: split there
    max_gap_s: float = 120.0  # time gaps longer than this split the trace
    min_length_m: float = 200.0  # in-scene pieces shorter than this are dropped
    min_points: int = 3  # pieces with fewer points are dropped
    classify_by: str = "activity"  # "activity" (see activity_gap_s) or "trace" (each on its own)


def _drop(trace: Trace, reason: str) -> dict:
    return {"file": trace.file, "name": trace.name, "reason": reason}


def _time_problem(trace: Trace) -> str | None:
    """Why a trace's timestamps cannot be used, or None."""
    if trace.t is None:
        return "no timestamps"
    if trace.time_issue:
        return trace.time_issue
    t = trace.t
    if len(t) < 2:
        return "fewer than 2 timed points"
    if np.isnan(t).any():
        return f"timestamps missing on {int(np.isnan(t).sum())} of {len(t)} points"
    span = float(t.max() - t.min())
    if span < 1.0:
        return f"broken timestamps: all {len(t)} points within {span:.3f} s"
    dt = np.diff(t)
    if (dt < 0).any():
        i = int(np.flatnonzero(dt < 0)[0])
        return f"broken timestamps: time goes back {-dt[i]:.1f} s at point {i + 1}"
    return None


def _subset(trace: Trace, idx: np.ndarray, name: str | None = None) -> Trace:
    return replace(
        trace,
        name=trace.name if name is None else name,
        lon=trace.lon[idx],
        lat=trace.lat[idx],
        t=None if trace.t is None else trace.t[idx],
    )


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) index ranges of the True runs of a boolean array."""
    if len(mask) == 0:
        return []
    d = np.diff(np.r_[0, mask.astype(np.int8), 0])
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def window_speed(trace: Trace, window_s: float) -> np.ndarray:
    """Speed (m/s) at each point: displacement between the points window_s/2 before and after."""
    t, n = trace.t, len(trace)
    if n < 2:
        return np.zeros(n)
    i = np.arange(n)
    j = np.minimum(np.searchsorted(t, t - window_s / 2, side="left"), np.maximum(i - 1, 0))
    k = np.maximum(np.searchsorted(t, t + window_s / 2, side="right") - 1, np.minimum(i + 1, n - 1))
    d = np.asarray(_GEOD.inv(trace.lon[j], trace.lat[j], trace.lon[k], trace.lat[k])[2])
    return d / np.maximum(t[k] - t[j], 1e-6)


def _local_xy(trace: Trace) -> tuple[np.ndarray, np.ndarray]:
    """Equirectangular metres around the trace (exact enough for distances under a few km)."""
    lat0 = math.radians(float(np.mean(trace.lat)))
    r = 6_371_008.8
    return np.radians(trace.lon) * r * math.cos(lat0), np.radians(trace.lat) * r


def stop_mask(trace: Trace, radius_m: float, min_s: float) -> np.ndarray:
    """True on the points of stops: runs that stay within ``radius_m`` of their first point for ``min_s``.

    Stay-point detection (Li et al. 2008), extended over the points that stay within ``radius_m``
    of the stop's centroid: robust to GPS jitter and drift, which make point-to-point speeds of a
    standing vehicle look like walking.
    """
    x, y = _local_xy(trace)
    xs, ys, ts = x.tolist(), y.tolist(), trace.t.tolist()
    n, r2 = len(xs), radius_m * radius_m
    mask = np.zeros(n, bool)
    i = 0
    while i < n - 1:
        j = i + 1
        while j < n and (xs[j] - xs[i]) ** 2 + (ys[j] - ys[i]) ** 2 <= r2:
            j += 1
        if ts[j - 1] - ts[i] >= min_s:
            # extend over the stop's drifting tail: points still within radius of its centroid
            cx, cy = sum(xs[i:j]) / (j - i), sum(ys[i:j]) / (j - i)
            while j < n and (xs[j] - cx) ** 2 + (ys[j] - cy) ** 2 <= r2:
                j += 1
            mask[i:j] = True
            i = j
        else:
            i += 1
    return mask


def _split_and_cut(trace: Trace, cfg: TraceFilterConfig) -> tuple[list[Trace], np.ndarray, np.ndarray]:
    """Pieces of a timed trace split at gaps/jumps with stops cut out, plus moving speeds and their durations."""
    t = trace.t
    keep = np.r_[True, np.diff(t) > 0]  # merge duplicate-time points
    tr = _subset(trace, np.flatnonzero(keep))
    dist = _step_lengths(tr.lon, tr.lat)
    dt = np.diff(tr.t)
    brk = (dt > cfg.max_gap_s) | (dist / dt > cfg.max_jump_speed)
    bounds = np.r_[0, np.flatnonzero(brk) + 1, len(tr)]
    pieces, speeds, weights = [], [], []
    for a, b in itertools.pairwise(bounds):
        if b - a < 2:
            continue
        p = _subset(tr, np.arange(a, b))
        v = window_speed(p, cfg.speed_window_s)
        still = v < cfg.stationary_speed
        drop = np.zeros(len(p), bool)
        if not p.interpolated_times:
            for s, e in _runs(stop_mask(p, cfg.stop_radius_m, cfg.stationary_min_s)):
                drop[s + 1 : e - 1] = True  # keep where the vehicle arrived and where it left
        # time each point represents: half the intervals on either side
        dur = np.zeros(len(p))
        dti = np.diff(p.t)
        dur[:-1] += dti / 2
        dur[1:] += dti / 2
        # Stops are standing time however much the GPS drifts (3 m jitter reads as ~0.5-1 m/s):
        # left out of the median, or a car standing most of its time is taken for a walker.
        moving = ~(still | drop)
        speeds.append(v[moving])
        weights.append(dur[moving])
        pieces.append(_subset(p, np.flatnonzero(~drop)))
    sp = np.concatenate(speeds) if speeds else np.zeros(0)
    w = np.concatenate(weights) if weights else np.zeros(0)
    return pieces, sp, w


def _weighted_median(x: np.ndarray, w: np.ndarray) -> float:
    if len(x) == 0 or w.sum() <= 0:
        return 0.0
    o = np.argsort(x)
    cw = np.cumsum(w[o])
    return float(x[o][np.searchsorted(cw, cw[-1] / 2)])


def _clip_to_grid(trace: Trace, grid: SceneGrid) -> list[Trace]:
    """In-scene runs of a trace (points inside the grid footprint)."""
    x, y = transformer(4326, grid.crs).transform(trace.lon, trace.lat)
    left, bottom, right, top = grid.bounds
    inside = (x >= left) & (x < right) & (y > bottom) & (y <= top)
    return [_subset(trace, np.arange(s, e)) for s, e in _runs(inside)]


def _activities(traces: list[Trace], gap_s: float) -> list[tuple[str, int]]:
    """Activity key per trace: traces of one file chained while each starts < gap_s after the last ends.

    A logger splits one outing into tracks or segments (Garmin's "ACTIVE LOG #2", ...); traces
    that overlap in time or lie hours apart are separate recordings (other drivers, other days).
    """
    keys: list[tuple[str, int]] = [("", 0)] * len(traces)
    by_file: dict[str, list[int]] = {}
    for i, tr in enumerate(traces):
        by_file.setdefault(tr.file, []).append(i)
    for file, idx in by_file.items():
        idx.sort(key=lambda i: traces[i].t[0])
        chain, end = 0, -np.inf
        for i in idx:
            t0 = float(traces[i].t[0])
            if not end <= t0 <= end + gap_s:  # overlapping or long after: another recording
                chain += 1
            keys[i] = (file, chain)
            end = float(traces[i].t[-1])
    return keys


def filter_traces(
    traces: Iterable[Trace], grid: SceneGrid, config: TraceFilterConfig | None = None
) -> tuple[list[Trace], list[dict]]:
    """Vehicle traces clipped to the scene (kept pieces) and the dropped traces with their reasons."""
    cfg = config or TraceFilterConfig()
    if cfg.classify_by not in ("activity", "trace"):
        raise ValueError(f"classify_by must be 'activity' or 'trace', got {cfg.classify_by!r}")
    dropped: list[dict] = []
    staged: list[tuple[Trace, list[Trace], np.ndarray, np.ndarray]] = []
    for tr in traces:
        problem = _time_problem(tr)
        if problem:
            dropped.append(_drop(tr, problem))
            continue
        staged.append((tr, *_split_and_cut(tr, cfg)))
    if cfg.classify_by == "activity":
        keys = _activities([s[0] for s in staged], cfg.activity_gap_s)
    else:
        keys = list(range(len(staged)))
    act_speed: dict[Any, list[np.ndarray]] = {}
    act_weight: dict[Any, list[np.ndarray]] = {}
    for key, (_, _, v, w) in zip(keys, staged):
        act_speed.setdefault(key, []).append(v)
        act_weight.setdefault(key, []).append(w)
    kept: list[Trace] = []
    for key, (tr, pieces, _, _) in zip(keys, staged):
        v, w = np.concatenate(act_speed[key]), np.concatenate(act_weight[key])
        no_piece = f"no usable piece: every step is a gap > {cfg.max_gap_s:g} s or a GPS jump"
        if len(v) == 0:
            reason = no_piece if not pieces else f"stationary: never moves faster than {cfg.stationary_speed:g} m/s"
            dropped.append(_drop(tr, reason))
            continue
        med = _weighted_median(v, w)
        scope = "activity" if cfg.classify_by == "activity" else "trace"
        if med < cfg.min_vehicle_speed:
            dropped.append(_drop(tr, f"walking speed: {scope} median {med:.2f} m/s < {cfg.min_vehicle_speed:g} m/s"))
            continue
        if med > cfg.max_vehicle_speed:
            dropped.append(_drop(tr, f"too fast for a ground vehicle: {scope} median {med:.1f} m/s"))
            continue
        if not pieces:
            dropped.append(_drop(tr, no_piece))
            continue
        inscene = [q for p in pieces for q in _clip_to_grid(p, grid)]
        if not inscene:
            dropped.append(_drop(tr, "outside the scene"))
            continue
        good = [q for q in inscene if len(q) >= max(cfg.min_points, 2) and q.length_m >= cfg.min_length_m]
        if not good:
            longest = max(q.length_m for q in inscene)
            dropped.append(_drop(tr, f"too short in the scene: longest piece {longest:.0f} m < {cfg.min_length_m:g} m"))
            continue
        for k, q in enumerate(good):
            kept.append(q if len(good) == 1 else replace(q, name=f"{tr.name} #{k}"))
    return kept, dropped


# ---------------------------------------------------------------------------------------------
# trajectories


@dataclass
class Trajectory:
    """A start-to-goal driven route in the scene CRS, as the training target."""

    id: str
    source: str
    xy: np.ndarray  # float64 (N, 2) in the grid CRS
    length_m: float
    start: tuple[float, float]
    goal: tuple[float, float]
    meta: dict = field(default_factory=dict)


def trace_xy(trace: Trace, crs: Any) -> np.ndarray:
    """(N, 2) positions of a trace in ``crs``."""
    x, y = transformer(4326, crs).transform(trace.lon, trace.lat)
    return np.column_stack([x, y]).astype(np.float64)


def _arclength(xy: np.ndarray, unit_m: float) -> np.ndarray:
    return np.r_[0.0, np.cumsum(np.hypot(*np.diff(xy, axis=0).T))] * unit_m


def _cut(xy: np.ndarray, s: np.ndarray, a: float, b: float) -> np.ndarray:
    """The part of a polyline between arclengths a and b, with interpolated end points."""
    inner = np.flatnonzero((s > a) & (s < b))
    ends = np.column_stack([np.interp([a, b], s, xy[:, 0]), np.interp([a, b], s, xy[:, 1])])
    return np.vstack([ends[:1], xy[inner], ends[1:]])


def _make_traj(tid: str, source: str, xy: np.ndarray, unit_m: float, meta: dict) -> Trajectory:
    length = float(_arclength(xy, unit_m)[-1])
    return Trajectory(tid, source, xy, length, (float(xy[0, 0]), float(xy[0, 1])),
                      (float(xy[-1, 0]), float(xy[-1, 1])), meta)


def traces_to_trajectories(kept: Iterable[Trace], grid: SceneGrid) -> list[Trajectory]:
    """Each kept trace whole, as a Trajectory, one per trace in order (for km driven and the OSM share)."""
    unit_m = linear_unit_to_metres(grid.crs)
    out = []
    for i, tr in enumerate(kept):
        xy = trace_xy(tr, grid.crs)
        out.append(_make_traj(f"{Path(tr.file).stem}:{tr.name}:full{i}", Path(tr.file).name, xy, unit_m,
                              {"trace": tr.name}))
    return out


def directness(xy: np.ndarray) -> float:
    """Straight start-goal distance over driven length (1 = straight, ~0 = a closed loop)."""
    length = float(np.hypot(*np.diff(xy, axis=0).T).sum())
    return float(np.hypot(*(xy[-1] - xy[0]))) / length if length > 0 else 0.0


def augment_trajectories(
    kept: Iterable[Trace],
    grid: SceneGrid,
    rng: np.random.Generator,
    min_len_m: float = 200.0,
    max_len_m: float = 1500.0,
    per_km: float = 2.0,
    max_per_trace: int = 20,
    min_directness: float = 0.0,
    tries_per_window: int = 20,
) -> list[Trajectory]:
    """Random start-goal windows of ``min_len_m``..``max_len_m`` along each kept trace.

    A trace of length L yields up to ``clip(ceil(per_km * L / 1000), 1, max_per_trace)``
    windows (overlap allowed); one no longer than ``max_len_m`` contributes itself whole as the
    first; traces shorter than ``min_len_m`` yield none. With ``min_directness`` > 0 a window
    must be goal-directed (straight start-goal distance / driven length >= it) and is redrawn
    otherwise, at most ``tries_per_window`` times per window wanted. The default keeps every
    window: whole drives end at real origins and destinations, which the corridor grouping
    needs; the benchmark selects goal-directed queries itself (``--min-directness``).
    """
    if not 0 < min_len_m <= max_len_m:
        raise ValueError(f"need 0 < min_len_m <= max_len_m, got {min_len_m}, {max_len_m}")
    unit_m = linear_unit_to_metres(grid.crs)
    out: list[Trajectory] = []
    for tr in kept:
        xy = trace_xy(tr, grid.crs)
        if len(xy) < 2:
            continue
        s = _arclength(xy, unit_m)
        total = float(s[-1])
        if total < min_len_m:
            continue
        n = int(np.clip(math.ceil(per_km * total / 1000.0), 1, max_per_trace))
        stem, src = Path(tr.file).stem, Path(tr.file).name
        segs: list[tuple[float, float, np.ndarray]] = []
        if total <= max_len_m:
            seg = _cut(xy, s, 0.0, total)
            if directness(seg) >= min_directness:
                segs.append((0.0, total, seg))
        for _ in range(tries_per_window * n):
            if len(segs) >= n:
                break
            length = rng.uniform(min_len_m, min(max_len_m, total))
            a = rng.uniform(0.0, total - length)
            seg = _cut(xy, s, a, a + length)
            if directness(seg) >= min_directness:
                segs.append((a, a + length, seg))
        for k, (a, b, seg) in enumerate(segs):
            out.append(_make_traj(f"{stem}:{tr.name}:{k:03d}", src, seg, unit_m,
                                  {"trace": tr.name, "from_m": round(a, 2), "to_m": round(b, 2),
                                   "directness": round(directness(seg), 3)}))
    return out


def trajectories_geojson(trajs: Iterable[Trajectory], crs: Any) -> dict:
    """FeatureCollection of trajectories in the scene CRS (what ``scene.load_trajectories`` reads)."""
    from rasterio.crs import CRS

    crs = CRS.from_user_input(crs)
    feats = []
    for tj in trajs:
        feats.append({
            "type": "Feature",
            "geometry": {"type": "LineString", "coordinates": np.round(tj.xy, 3).tolist()},
            "properties": {
                "id": tj.id,
                "source": tj.source,
                "length_m": round(float(tj.length_m), 3),
                "start": [round(float(v), 3) for v in tj.start],
                "goal": [round(float(v), 3) for v in tj.goal],
                "n_points": len(tj.xy),
            },
        })
    gj: dict = {"type": "FeatureCollection", "features": feats}
    epsg = crs.to_epsg()
    # the pre-RFC 7946 "crs" member: QGIS and GDAL use it to place scene-CRS coordinates
    gj["crs"] = {"type": "name", "properties": {"name": f"urn:ogc:def:crs:EPSG::{epsg}" if epsg else crs.to_wkt()}}
    return gj


def share_outside_osm(trajs: Iterable[Any], features: Any, buffer_m: float = 5.0) -> float:
    """Share of traversed distance farther than ``buffer_m`` from OSM roads, tracks and paths (NaN if none driven)."""
    import shapely

    from lightning_trav.data.osm import WAY_CLASSES, way_class

    unit_m = linear_unit_to_metres(features.crs)
    lines = [g for g, tags in features.ways if way_class(tags) in WAY_CLASSES]
    tree = shapely.STRtree(lines) if lines else None
    buf = buffer_m / unit_m
    step = min(1.0, buffer_m / 5.0) / unit_m  # sample spacing along the trajectories
    total = outside = 0.0
    for tj in trajs:
        xy = np.asarray(tj["xy"] if isinstance(tj, dict) else getattr(tj, "xy", tj), dtype=np.float64)
        if len(xy) < 2:
            continue
        d = np.diff(xy, axis=0)
        seg_len = np.hypot(d[:, 0], d[:, 1])
        n = np.maximum(np.ceil(seg_len / step).astype(np.int64), 1)
        seg = np.repeat(np.arange(len(d)), n)
        k = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)
        mid = xy[seg] + d[seg] * ((k + 0.5) / n[seg])[:, None]  # sub-segment midpoints
        w = (seg_len / n)[seg]
        near = np.zeros(len(mid), bool)
        if tree is not None:
            hit = tree.query(shapely.points(mid), predicate="dwithin", distance=buf)[0]
            near[np.unique(hit)] = True
        total += float(w.sum())
        outside += float(w[~near].sum())
    return outside / total if total > 0 else float("nan")
