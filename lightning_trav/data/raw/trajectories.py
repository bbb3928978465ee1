"""Trajectories from kept GPS traces: whole drives, random start-goal windows, GeoJSON, OSM share.

A ``Trajectory`` is a driven route in the scene CRS, the training target: ``traces_to_trajectories``
gives each kept trace whole (km driven, the share outside OSM), ``augment_trajectories`` draws
start-goal windows along them, ``trajectories_geojson`` is what ``scene.load_trajectories`` reads.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lightning_trav.data.raw.trace_read import Trace
from lightning_trav.geo.crs import linear_unit_to_metres, transformer
from lightning_trav.geo.grid import SceneGrid
from lightning_trav.geo.polyline import cumulative_length, directness, section, segment_lengths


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


def _make_traj(tid: str, source: str, xy: np.ndarray, unit_m: float, meta: dict) -> Trajectory:
    length = float(cumulative_length(xy)[-1] * unit_m)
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
        s = cumulative_length(xy) * unit_m
        total = float(s[-1])
        if total < min_len_m:
            continue
        n = int(np.clip(math.ceil(per_km * total / 1000.0), 1, max_per_trace))
        stem, src = Path(tr.file).stem, Path(tr.file).name
        segs: list[tuple[float, float, np.ndarray]] = []
        if total <= max_len_m:
            seg = section(xy, s, 0.0, total)
            if directness(seg) >= min_directness:
                segs.append((0.0, total, seg))
        for _ in range(tries_per_window * n):
            if len(segs) >= n:
                break
            length = rng.uniform(min_len_m, min(max_len_m, total))
            a = rng.uniform(0.0, total - length)
            seg = section(xy, s, a, a + length)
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

    from lightning_trav.data.raw.osm import WAY_CLASSES, way_class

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
        seg_len = segment_lengths(xy)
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
