"""OpenStreetMap features: read GPKG/GeoJSON (any layers, any CRS) or .osm/.osm.gz/.pbf, rasterise masks.

Class mapping (tags -> scene mask). Lines are burned as their nominal width (``width=*`` in
metres when tagged, else the default below), and also along the centreline with all_touched so
that a way narrower than a cell never breaks up:

=============  =====================================================================  ==========
mask           OSM tags                                                               width (m)
=============  =====================================================================  ==========
osm_road       highway = motorway, trunk, primary, secondary, tertiary (+ ``_link``),  14 .. 4
               unclassified, residential, living_street, service, road, pedestrian,
               busway
osm_track      highway = track (``tracktype`` grade1..grade5 kept in the tags)         3
osm_path       highway = path, footway, bridleway, cycleway, steps                    1 .. 2
osm_water      waterway = river, stream, canal, drain, ditch, brook, tidal_channel    10 .. 1
               (lines); natural = water, landuse = reservoir / basin, water = *,
               waterway = riverbank / dock (polygons, filled)
=============  =====================================================================  ==========

The reader keeps every way tagged ``highway`` or ``waterway`` as mapped (so counts match the
source); the table decides what is burned. Not burned: ways in tunnels (``tunnel`` other than
``no``, culverts and building passages included: the surface above is not the way), culverted
waterways, and any other value (``highway`` = proposed / construction / platform / corridor ...,
``waterway`` = dam / weir / lock_gate / riverbank lines -- riverbank areas are water polygons).

GPKG, GeoJSON, Shapefile, FlatGeobuf ... go through pyogrio: every layer is read (any names),
points and tables skipped; tags come from columns named after OSM keys and, for files written
by GDAL's OSM driver, from the ``other_tags`` hstore column. OSM XML/PBF go through osmium with
node locations (ways) and its area assembler (closed ways and multipolygon relations for
water). Everything is reprojected to the target CRS (always_xy) and clipped to the bounds plus
a margin.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from pyproj.exceptions import CRSError as PCRSError
from pyproj.exceptions import ProjError
from rasterio.crs import CRS
from rasterio.errors import CRSError
from rasterio.features import rasterize
from shapely.geometry.base import BaseGeometry

from lightning_trav import InputError
from lightning_trav.data.raw.runs import true_runs
from lightning_trav.geo.crs import linear_unit_to_metres, transformer
from lightning_trav.geo.grid import SceneGrid

ROAD_WIDTHS = {
    "motorway": 14.0, "motorway_link": 7.0, "trunk": 12.0, "trunk_link": 7.0,
    "primary": 10.0, "primary_link": 6.0, "secondary": 8.0, "secondary_link": 6.0,
    "tertiary": 7.0, "tertiary_link": 5.0, "unclassified": 5.0, "residential": 6.0,
    "living_street": 5.0, "service": 4.0, "road": 5.0, "pedestrian": 5.0, "busway": 6.0,
}
TRACK_WIDTHS = {"track": 3.0}
PATH_WIDTHS = {"path": 1.0, "footway": 1.5, "bridleway": 2.0, "cycleway": 2.0, "steps": 1.5}
WATERWAY_WIDTHS = {
    "river": 10.0, "canal": 8.0, "tidal_channel": 5.0, "stream": 2.0, "brook": 1.5,
    "drain": 1.5, "ditch": 1.0,
}
WATER_AREA_TAGS = {"natural": {"water"}, "landuse": {"reservoir", "basin"}, "waterway": {"riverbank", "dock"}}
WAY_CLASSES = ("osm_road", "osm_track", "osm_path")
MASKS = ("osm_road", "osm_track", "osm_path", "osm_water")
KEEP_KEYS = ("highway", "tracktype", "waterway", "natural", "landuse", "water", "width", "tunnel",
             "culvert", "area", "surface", "name", "layer", "bridge", "smoothness")
_OSM_SUFFIXES = (".osm", ".osm.gz", ".osm.bz2", ".pbf", ".osm.pbf", ".o5m", ".osc")
_CLASS_WIDTHS = {"osm_road": ROAD_WIDTHS, "osm_track": TRACK_WIDTHS, "osm_path": PATH_WIDTHS}


@dataclass
class OsmFeatures:
    """OSM geometries in ``crs`` with their tags: every highway/waterway way, and water areas."""

    crs: CRS
    ways: list[tuple[BaseGeometry, dict]] = field(default_factory=list)  # LineString / MultiLineString
    water_polygons: list[tuple[BaseGeometry, dict]] = field(default_factory=list)  # Polygon / MultiPolygon
    source: str = ""

    def count(self, key: str, value: str | None = None) -> int:
        """Number of ways whose tag ``key`` is set (to ``value`` when given)."""
        return sum(1 for _, t in self.ways if key in t and (value is None or t[key] == value))


def _tunnel(tags: dict) -> bool:
    return tags.get("tunnel", "no") not in ("no", "", None)


def way_class(tags: dict) -> str | None:
    """The mask a line feature burns into (osm_road/osm_track/osm_path/osm_water) or None."""
    hw = tags.get("highway")
    if hw and not _tunnel(tags):
        for cls, widths in _CLASS_WIDTHS.items():
            if hw in widths:
                return cls
    ww = tags.get("waterway")
    if ww in WATERWAY_WIDTHS and not _tunnel(tags) and tags.get("culvert", "no") == "no":
        return "osm_water"
    return None


def is_water_area(tags: dict) -> bool:
    """True for polygons that are open water."""
    if "water" in tags and tags["water"] not in ("no", ""):
        return True
    return any(tags.get(k) in vals for k, vals in WATER_AREA_TAGS.items())


def way_width_m(tags: dict) -> float:
    """Nominal full width in metres: the ``width`` tag when it parses, else the class default."""
    w = tags.get("width")
    if w:
        m = re.match(r"^\s*([0-9]+(?:[.,][0-9]+)?)\s*(m|meters?|metres?)?\s*$", str(w))
        if m:
            val = float(m.group(1).replace(",", "."))
            if 0 < val < 200:
                return val
    cls = way_class(tags)
    if cls == "osm_water":
        return WATERWAY_WIDTHS[tags["waterway"]]
    if cls:
        return _CLASS_WIDTHS[cls][tags["highway"]]
    return 0.0


def _is_way(tags: dict) -> bool:
    """Ways the reader keeps (all highway/waterway lines; ``way_class`` decides what is burned)."""
    return "highway" in tags or "waterway" in tags


def _relevant(tags: dict) -> bool:
    return _is_way(tags) or is_water_area(tags)


# ---------------------------------------------------------------------------------------------
# reading


def _is_osm_file(path: Path) -> bool:
    name = path.name.lower()
    return any(name.endswith(s) for s in _OSM_SUFFIXES)


def _target_bounds_in(bounds: tuple | None, margin: float, crs: CRS, src: Any) -> tuple | None:
    """Target bounds + margin, transformed into the ``src`` CRS (for a bbox read filter)."""
    if bounds is None:
        return None
    left, bottom, right, top = bounds
    left, bottom, right, top = left - margin, bottom - margin, right + margin, top + margin
    tr = transformer(crs, src)
    return tuple(tr.transform_bounds(left, bottom, right, top, densify_pts=21))


def _reproject(geoms: list[BaseGeometry], src: Any, dst: CRS) -> list[BaseGeometry]:
    """Geometries reprojected (one vectorised pyproj call for all coordinates)."""
    if not geoms:
        return []
    if CRS.from_user_input(src) == dst:
        return geoms
    tr = transformer(src, dst)

    def fn(c: np.ndarray) -> np.ndarray:
        x, y = tr.transform(c[:, 0], c[:, 1])
        return np.column_stack([x, y])

    return list(shapely.transform(np.asarray(geoms, dtype=object), fn))


def _parse_hstore(text: str | None) -> dict:
    """Tags from GDAL's OSM ``other_tags`` column: '"k"=>"v","k2"=>"v2"'."""
    if not text:
        return {}
    return {k: v for k, v in re.findall(r'"((?:[^"\\]|\\.)*)"=>"((?:[^"\\]|\\.)*)"', text)}


def _add(out: OsmFeatures, geom: BaseGeometry, tags: dict) -> None:
    """Sort a feature into ways / water polygons by geometry type and tags."""
    if geom is None or geom.is_empty or not np.all(np.isfinite(geom.bounds)):
        return  # nothing, or outside the target projection's domain
    kind = geom.geom_type
    tags = {k: v for k, v in tags.items() if k in KEEP_KEYS}
    if kind in ("Polygon", "MultiPolygon"):
        if is_water_area(tags):
            out.water_polygons.append((geom, tags))
        elif _is_way(tags):
            out.ways.append((geom.boundary, tags))  # a highway/waterway mapped as an area: its outline
    elif kind in ("LineString", "MultiLineString", "LinearRing"):
        if _is_way(tags):
            out.ways.append((geom, tags))
        elif is_water_area(tags) and kind != "MultiLineString" and geom.is_closed and len(geom.coords) >= 4:
            out.water_polygons.append((shapely.Polygon(geom.coords), tags))
    elif kind == "GeometryCollection":
        for g in geom.geoms:
            _add(out, g, tags)


def _read_ogr(path: Path, crs: CRS, bounds: tuple | None, margin: float) -> OsmFeatures:
    import pyogrio
    from pyogrio.errors import DataLayerError, DataSourceError, FieldError, GeometryError

    try:
        layers = pyogrio.list_layers(path)
    except DataSourceError as exc:
        raise InputError(f"{path}: not a readable vector file ({str(exc).splitlines()[0]})") from None
    out = OsmFeatures(crs, source=str(path))
    n_geo_layers = 0
    for lname, gtype in layers:
        if gtype is None:
            continue  # attribute table
        info = pyogrio.read_info(path, layer=lname)
        n_geo_layers += 1
        # columns named after OSM keys, in any case (HIGHWAY, Highway ...)
        fields = [f for f in info["fields"] if f.lower() in KEEP_KEYS or f.lower() == "other_tags"]
        src_crs = info["crs"]
        lyr_bounds = info.get("total_bounds")
        if src_crs is None:
            # GeoJSON is WGS84 by definition; elsewhere accept only coordinates that are lon/lat
            b = lyr_bounds if lyr_bounds is not None else (0, 0, 0, 0)
            if np.all(np.isfinite(b)) and -180 <= b[0] <= b[2] <= 180 and -90 <= b[1] <= b[3] <= 90:
                src_crs = "EPSG:4326"
            else:
                raise InputError(f"{path}: layer {lname!r} has no CRS and its coordinates are not lon/lat")
        bbox = _target_bounds_in(bounds, margin, crs, src_crs)
        try:
            _, _, wkb, field_data = pyogrio.raw.read(path, layer=lname, columns=fields, bbox=bbox)
        except (DataLayerError, DataSourceError, FieldError, GeometryError) as exc:
            raise InputError(f"{path}: layer {lname!r} unreadable ({str(exc).splitlines()[0]})") from None
        if wkb is None or len(wkb) == 0:
            continue
        geoms = shapely.from_wkb(wkb)
        cols = {f.lower(): field_data[i] for i, f in enumerate(fields)}
        tag_rows = []
        for r in range(len(geoms)):
            tags = {}
            if "other_tags" in cols:
                tags.update(_parse_hstore(cols["other_tags"][r]))
            for f, col in cols.items():
                if f != "other_tags" and col[r] is not None and str(col[r]) not in ("", "nan", "None"):
                    tags[f] = str(col[r])
            tag_rows.append(tags)
        sel = [i for i, tags in enumerate(tag_rows) if geoms[i] is not None and _relevant(tags)]
        projected = _reproject([geoms[i] for i in sel], src_crs, crs)
        for g, i in zip(projected, sel):
            _add(out, g, tag_rows[i])
    if n_geo_layers == 0:
        raise InputError(f"{path}: no vector layer with geometries")
    return out


def _read_osmium(path: Path, crs: CRS, bounds: tuple | None, margin: float) -> OsmFeatures:
    import osmium

    bb = _target_bounds_in(bounds, margin, crs, "EPSG:4326")
    lines_ll: list[tuple[np.ndarray, dict]] = []
    polys_ll: list[tuple[BaseGeometry, dict]] = []

    def overlaps(xy: np.ndarray) -> bool:
        if bb is None:
            return True
        return not (xy[:, 0].max() < bb[0] or xy[:, 0].min() > bb[2]
                    or xy[:, 1].max() < bb[1] or xy[:, 1].min() > bb[3])

    area_filter = osmium.filter.KeyFilter("natural", "landuse", "water", "waterway")
    try:
        fp = (
            osmium.FileProcessor(str(path))
            .with_locations()
            .with_areas(area_filter)
            .with_filter(osmium.filter.EntityFilter(osmium.osm.WAY | osmium.osm.AREA))
            .with_filter(osmium.filter.KeyFilter("highway", "waterway", "natural", "landuse", "water"))
        )
        for obj in fp:
            tags = {t.k: t.v for t in obj.tags if t.k in KEEP_KEYS}
            if obj.is_way():
                if not _is_way(tags):
                    continue
                locs = [n.location for n in obj.nodes]
                ok = np.array([loc.valid() for loc in locs], bool)
                xy = np.array([(loc.lon, loc.lat) if v else (np.nan, np.nan) for loc, v in zip(locs, ok)],
                              dtype=np.float64).reshape(-1, 2)
                # a way cut by the extract's border keeps its runs of located nodes
                for s, e in true_runs(ok):
                    if e - s >= 2 and overlaps(xy[s:e]):
                        lines_ll.append((xy[s:e], tags))
            elif obj.is_area() and is_water_area(tags):
                polys = []
                for outer in obj.outer_rings():
                    shell = [(n.lon, n.lat) for n in outer]
                    holes = [[(n.lon, n.lat) for n in inner] for inner in obj.inner_rings(outer)]
                    if len(shell) >= 4:
                        polys.append(shapely.Polygon(shell, [h for h in holes if len(h) >= 4]))
                if polys:
                    g = polys[0] if len(polys) == 1 else shapely.MultiPolygon(polys)
                    if overlaps(np.asarray(g.envelope.exterior.coords)):
                        polys_ll.append((g, tags))
    except RuntimeError as exc:
        raise InputError(f"{path}: not a readable OSM file ({str(exc).splitlines()[0]})") from None
    out = OsmFeatures(crs, source=str(path))
    geoms = [shapely.LineString(xy) for xy, _ in lines_ll] + [g for g, _ in polys_ll]
    tags_all = [t for _, t in lines_ll] + [t for _, t in polys_ll]
    for g, t in zip(_reproject(geoms, "EPSG:4326", crs), tags_all):
        _add(out, g, t)
    return out


def _clip(features: OsmFeatures, bounds: tuple, margin: float) -> OsmFeatures:
    """Features clipped to bounds + margin (in the features' CRS)."""
    left, bottom, right, top = bounds
    box = (left - margin, bottom - margin, right + margin, top + margin)

    def clip(items: list) -> list:
        if not items:
            return []
        clipped = shapely.clip_by_rect(np.asarray([g for g, _ in items], dtype=object), *box)
        return [(g, t) for g, (_, t) in zip(clipped, items) if not g.is_empty]

    return OsmFeatures(features.crs, clip(features.ways), clip(features.water_polygons), features.source)


def read_osm(path: str | Path, crs: Any, bounds: tuple | None = None, margin: float = 100.0) -> OsmFeatures:
    """Roads, tracks, paths, waterways and water areas of an OSM file in ``crs``, clipped to ``bounds`` + margin."""
    path = Path(path)
    crs = CRS.from_user_input(crs)
    if not path.exists():
        raise InputError(f"{path}: file not found")
    if path.stat().st_size == 0:
        raise InputError(f"{path}: empty file")
    margin_units = margin / linear_unit_to_metres(crs) if crs.is_projected else margin / 111_000.0
    try:
        feats = (_read_osmium if _is_osm_file(path) else _read_ogr)(path, crs, bounds, margin_units)
    except (ProjError, PCRSError, CRSError) as exc:
        raise InputError(f"{path}: cannot transform to the scene CRS ({str(exc).splitlines()[0]})") from None
    return _clip(feats, bounds, margin_units) if bounds is not None else feats


# ---------------------------------------------------------------------------------------------
# rasterising


def _burn(grid: SceneGrid, lines: list[tuple[BaseGeometry, float]], polys: list[BaseGeometry]) -> np.ndarray:
    """uint8 mask of lines (centreline all_touched + buffered to their width) and filled polygons."""
    mask = np.zeros(grid.shape, np.uint8)
    unit_m = linear_unit_to_metres(grid.crs)
    kw = {"out_shape": grid.shape, "transform": grid.transform, "fill": 0, "default_value": 1, "dtype": np.uint8}
    if lines:
        geoms = [g for g, _ in lines]
        mask |= rasterize(((g, 1) for g in geoms), all_touched=True, **kw)
        halfw = np.array([w / 2.0 / unit_m for _, w in lines])
        wide = halfw > grid.res * 0.5  # narrower ways are already covered by the centreline
        if wide.any():
            # round caps: ways meeting at an angle leave no notch at the junction
            bufs = shapely.buffer(np.asarray(geoms, dtype=object)[wide], halfw[wide], quad_segs=4)
            mask |= rasterize(((g, 1) for g in bufs if not g.is_empty), all_touched=False, **kw)
    if polys:
        mask |= rasterize(((g, 1) for g in polys), all_touched=False, **kw)
    return mask


def rasterize_osm(features: OsmFeatures, grid: SceneGrid) -> dict[str, np.ndarray]:
    """The four OSM masks, uint8 (H, W) on ``grid``: osm_road, osm_track, osm_path, osm_water."""
    if features.crs != grid.crs:
        raise ValueError(f"OSM features are in {features.crs}, the grid in {grid.crs}: read with the grid CRS")
    lines: dict[str, list] = {m: [] for m in MASKS}
    for g, tags in features.ways:
        cls = way_class(tags)
        if cls is not None:
            lines[cls].append((g, way_width_m(tags)))
    water = [g for g, _ in features.water_polygons]
    return {m: _burn(grid, lines[m], water if m == "osm_water" else []) for m in MASKS}


def osm_summary(features: OsmFeatures) -> dict[str, Any]:
    """Feature counts by class and tag, for reports and meta.json."""
    classes: dict[str, int] = {m: 0 for m in MASKS}
    for _, tags in features.ways:
        cls = way_class(tags)
        if cls:
            classes[cls] += 1
    return {
        **{f"n_{k}": v for k, v in classes.items()},
        "n_tracktype": features.count("tracktype") if features.ways else 0,
        "n_water_polygons": len(features.water_polygons),
        "km_ways": round(sum(g.length for g, t in features.ways if way_class(t) in WAY_CLASSES)
                         * linear_unit_to_metres(features.crs) / 1000.0, 3) if features.crs.is_projected else math.nan,
    }
