"""Writers for the raw dataset layout: LAZ (LAS 1.4), GPKG (OSM-like layers), KML, GPX, JSON.

Trace formats (what ``lightning_trav.data.raw.trace_read`` reads):
- KML 2.2: one ``<Placemark>`` per trace holding a ``<gx:Track>`` with one ``<when>`` (ISO 8601
  UTC, ``Z``) per ``<gx:coord>`` (``lon lat alt``, WGS84, altitude metres), in order.
- GPX 1.1: one ``<trk>`` per trace, one ``<trkseg>``, ``<trkpt lat= lon=>`` with ``<ele>`` and
  ``<time>``.
Every writer goes through a temp file renamed into place, so a crash leaves no partial file.
"""

from __future__ import annotations

import datetime as dt
import json
from pathlib import Path
from xml.sax.saxutils import escape

import laspy
import numpy as np
import pyogrio.raw
from pyproj import CRS as PCRS
from rasterio.crs import CRS

from lightning_trav.geo.raster_io import atomic_path

KML_NS = "http://www.opengis.net/kml/2.2"
GX_NS = "http://www.google.com/kml/ext/2.2"
GPX_NS = "http://www.topografix.com/GPX/1/1"
SCAN_ANGLE_UNIT_DEG = 0.006  # LAS 1.4 point formats 6-10


def write_laz(path: str | Path, x: np.ndarray, y: np.ndarray, z: np.ndarray, attrs: dict[str, np.ndarray],
              crs: CRS, date: dt.date) -> Path:
    """LAS 1.4 point format 6, LAZ-compressed (lazrs), CRS as a WKT VLR; ``attrs`` by LAS name."""
    header = laspy.LasHeader(point_format=6, version="1.4")
    header.scales = np.array([0.01, 0.01, 0.01])
    header.offsets = np.array([np.floor(x.min()), np.floor(y.min()), np.floor(z.min())]) if len(x) else np.zeros(3)
    header.add_crs(PCRS.from_wkt(crs.to_wkt()))
    header.system_identifier = "lightning_trav synthetic survey"
    header.generating_software = "lightning_trav synth"
    header.creation_date = date
    las = laspy.LasData(header)
    las.x, las.y, las.z = x, y, z
    for name, val in attrs.items():
        if name == "scan_angle":
            val = np.round(np.asarray(val) / SCAN_ANGLE_UNIT_DEG).astype(np.int16)
        las[name] = val
    path = Path(path)
    with atomic_path(path) as tmp:
        las.write(tmp, do_compress=path.suffix.lower() == ".laz", laz_backend=laspy.LazBackend.Lazrs)
    return path


def write_gpkg(path: str | Path, layers: dict[str, dict]) -> Path:
    """GeoPackage with one layer per entry: {"geometry": [shapely], "fields": {name: list}, "crs", "type"}."""
    import shapely

    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.unlink()  # the driver refuses to open an empty file as a GeoPackage
        first = True
        for name, layer in layers.items():
            if not layer["geometry"]:
                continue
            geom = np.array([shapely.to_wkb(g) for g in layer["geometry"]], dtype=object)
            names = list(layer["fields"])
            data, mask = [], []
            for k in names:
                vals = layer["fields"][k]
                mask.append(np.array([v is None for v in vals]))
                if all(v is None or isinstance(v, str) for v in vals):
                    data.append(np.array(["" if v is None else v for v in vals], dtype=object))
                else:
                    data.append(np.array([0 if v is None else v for v in vals]))
            pyogrio.raw.write(tmp, geom, data, names, field_mask=mask, layer=name, driver="GPKG",
                              geometry_type=layer["type"], crs=layer["crs"], append=not first)
            first = False
        if first:
            raise ValueError(f"{path}: no features to write")
    return path


def iso_times(start: np.datetime64, t: np.ndarray) -> list[str]:
    """ISO 8601 UTC strings of ``start`` + ``t`` seconds."""
    ts = start + (np.asarray(t) * 1000).round().astype("timedelta64[ms]")
    return [s + "Z" for s in np.datetime_as_string(ts, unit="s")]


def write_kml(path: str | Path, name: str, traces: list[dict]) -> Path:
    """KML 2.2 with one gx:Track Placemark per trace ({"id", "lon", "lat", "ele", "time": [iso]})."""
    out = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<kml xmlns="{KML_NS}" xmlns:gx="{GX_NS}">',
        f"<Document><name>{escape(name)}</name>",
    ]
    for tr in traces:
        out.append(f"<Placemark><name>{escape(tr['id'])}</name><gx:Track><altitudeMode>absolute</altitudeMode>")
        out.extend(f"<when>{w}</when>" for w in tr["time"])
        coords = zip(tr["lon"], tr["lat"], tr["ele"])
        out.extend(f"<gx:coord>{lo:.7f} {la:.7f} {el:.2f}</gx:coord>" for lo, la, el in coords)
        out.append("</gx:Track></Placemark>")
    out.append("</Document></kml>")
    return _write_text(path, "\n".join(out) + "\n")


def write_gpx(path: str | Path, traces: list[dict]) -> Path:
    """GPX 1.1 with one trk/trkseg per trace."""
    out = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<gpx version="1.1" creator="lightning_trav synth" xmlns="{GPX_NS}">',
    ]
    for tr in traces:
        out.append(f"<trk><name>{escape(tr['id'])}</name><trkseg>")
        out.extend(
            f'<trkpt lat="{la:.7f}" lon="{lo:.7f}"><ele>{el:.2f}</ele><time>{w}</time></trkpt>'
            for lo, la, el, w in zip(tr["lon"], tr["lat"], tr["ele"], tr["time"])
        )
        out.append("</trkseg></trk>")
    out.append("</gpx>")
    return _write_text(path, "\n".join(out) + "\n")


def write_json(path: str | Path, obj) -> Path:
    """Pretty JSON, atomically."""
    return _write_text(path, json.dumps(obj, indent=1) + "\n")


def _write_text(path: str | Path, text: str) -> Path:
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return path
