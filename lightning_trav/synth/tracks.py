"""The way network: a road, tracks that follow low slope and merge into each other, footpaths.

Ways are laid out with the project's planner on a construction cost (slope, water, noise), the
way builders' version of the drivers' problem. Only part of the network is mapped in OSM.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lightning_trav.geo.polyline import polyline_length
from lightning_trav.planning import astar, snap_to_traversable
from lightning_trav.synth.geometry import (
    block_mean,
    cells_to_polyline,
    distance_to,
    nearest_line,
    rasterise_lines,
)
from lightning_trav.synth.noise import smooth_noise, to_unit

# highway -> (width range m, planner cost of its surface); tracks by tracktype grade.
TRACK_GRADES = ("grade1", "grade2", "grade3", "grade4", "grade5")
SURFACE_COST = {"road": 0.02, "grade1": 0.03, "grade2": 0.05, "grade3": 0.08, "grade4": 0.12, "grade5": 0.17,
                "path": 0.32}


@dataclass
class Way:
    """One way: centreline in local metres, OSM tags, physical width, whether OSM maps it."""

    kind: str  # "road" | "track" | "path"
    highway: str  # OSM highway tag
    tracktype: str | None
    width: float
    xy: np.ndarray
    mapped: bool

    @property
    def surface_key(self) -> str:
        """Key into SURFACE_COST."""
        return "road" if self.kind == "road" else ("path" if self.kind == "path" else self.tracktype or "grade3")

    def to_dict(self) -> dict:
        """JSON form (without geometry)."""
        return {"kind": self.kind, "highway": self.highway, "tracktype": self.tracktype,
                "width_m": round(self.width, 2), "mapped_in_osm": self.mapped,
                "length_m": round(polyline_length(self.xy), 1)}


@dataclass
class Network:
    """Ways plus the nodes they join: ``entries`` on the scene edge, ``hubs`` inside."""

    ways: list[Way]
    entries: np.ndarray  # (E, 2) local metres, on the scene boundary
    hubs: np.ndarray  # (H, 2)


def construction_cost(rng: np.random.Generator, slope: np.ndarray, water: np.ndarray, stream: np.ndarray,
                      res: float) -> np.ndarray:
    """Where a way is cheap to build: gentle, dry ground; crossing a stream needs a culvert."""
    c = 0.04 + 0.9 * np.clip(slope / 18.0, 0.0, 1.0) ** 2 + 0.2 * to_unit(smooth_noise(rng, slope.shape, res, 40.0))
    c = np.minimum(c, 0.9)
    c[stream] = 0.9
    c[water & ~stream] = 1.0
    return c.astype(np.float32)


def _edge_point(rng: np.random.Generator, side: int, size: float) -> np.ndarray:
    t = rng.uniform(0.15, 0.85) * size
    return [np.array([t, 0.0]), np.array([size, t]), np.array([t, size]), np.array([0.0, t])][side]


def _to_cell(p: np.ndarray, res: float, n: int) -> tuple[int, int]:
    return int(np.clip(p[1] // res, 0, n - 1)), int(np.clip(p[0] // res, 0, n - 1))


def _new_runs(cells: np.ndarray, on_existing: np.ndarray, min_len: int) -> list[np.ndarray]:
    """Parts of a planned route that do not run along existing ways (joined by one cell)."""
    off = ~on_existing[cells[:, 0], cells[:, 1]]
    runs, i, n = [], 0, len(cells)
    while i < n:
        if not off[i]:
            i += 1
            continue
        j = i
        while j < n and off[j]:
            j += 1
        if j - i >= min_len:
            runs.append(cells[max(i - 1, 0) : min(j + 1, n)])
        i = j
    return runs


def _snap_to_edge(xy: np.ndarray, size: float, entry: np.ndarray | None) -> np.ndarray:
    # Cell centres stop half a cell short of the boundary; ways that enter the scene reach it.
    if entry is None:
        return xy
    for k in (0, -1):
        if np.hypot(*(xy[k] - entry)) < 3.0:
            xy[k] = entry
    return xy


def build_road_network(
    rng: np.random.Generator, slope: np.ndarray, water: np.ndarray, stream: np.ndarray, res: float, size: float
) -> Network:
    """Plan the road, tracks and paths over a ``res`` grid (slope in degrees, masks bool)."""
    n = slope.shape[0]
    cost = construction_cost(rng, slope, water, stream, res)
    n_entries = int(rng.integers(3, 6))
    sides = rng.permutation(np.r_[np.arange(4), rng.integers(0, 4, size=4)])[:n_entries]
    # The road crosses the scene: entries 0 and 1 on opposite sides.
    sides[1] = (sides[0] + 2) % 4
    entries, hubs = [], []
    for s in sides:
        for _ in range(20):
            p = _edge_point(rng, int(s), size)
            if all(np.hypot(*(p - q)) > 50.0 for q in entries):
                break
        entries.append(p)
    for _ in range(int(rng.integers(2, 5))):
        for _try in range(30):
            p = rng.uniform(0.18, 0.82, size=2) * size
            if all(np.hypot(*(p - q)) > 60.0 for q in entries + hubs) and not water[_to_cell(p, res, n)]:
                hubs.append(p)
                break
    cells_of = {}
    for i, p in enumerate(entries + hubs):
        cells_of[i] = snap_to_traversable(cost, _to_cell(p, res, n), radius=2.0 * n)
    nodes = entries + hubs
    ways: list[Way] = []
    network_mask = np.zeros(slope.shape, dtype=bool)

    def add(cells: np.ndarray, kind: str, endpoints: tuple[int, int]) -> None:
        if kind == "road":
            highway, grade, mapped = str(rng.choice(["unclassified", "service"])), None, True
            width = rng.uniform(4.5, 6.0)
        elif kind == "track":
            grade = str(rng.choice(TRACK_GRADES, p=[0.1, 0.25, 0.3, 0.2, 0.15]))
            highway, width, mapped = "track", rng.uniform(2.8, 3.6), bool(rng.random() < 0.4)
        else:
            highway, grade, width, mapped = "path", None, rng.uniform(1.0, 1.6), bool(rng.random() < 0.5)
        xy = cells_to_polyline(cells, res)
        for e in endpoints:
            if e < len(entries):
                xy = _snap_to_edge(xy, size, entries[e])
        if polyline_length(xy) < 10.0:
            return
        ways.append(Way(kind, highway, grade, float(width), xy, mapped))
        lab = rasterise_lines([xy], slope.shape, res)
        network_mask[lab > 0] = True

    road = astar(cost, cells_of[0], cells_of[1], length_weight=0.25)
    if road is not None:
        add(road.cells, "road", (0, 1))
    connected = [0, 1] if road is not None else [0]
    order = [i for i in rng.permutation(len(nodes)) if i not in connected]
    extra_loops = int(rng.integers(1, 3))
    todo = [(i, None) for i in order]
    # Loops between nodes already joined: they create alternative routes between the same ends.
    cand = [(a, b) for a in range(len(nodes)) for b in range(a + 1, len(nodes))
            if np.hypot(*(nodes[a] - nodes[b])) > 0.35 * size]
    for k in rng.permutation(len(cand))[:extra_loops]:
        todo.append(cand[int(k)])
    for a, b in todo:
        if b is None:
            b = min(connected, key=lambda j: np.hypot(*(nodes[a] - nodes[j])))
            discount = 0.015  # joining: run along existing ways as soon as they are near
        else:
            discount = 0.25  # loops: only a mild pull, so they find their own corridor
        c = cost.copy()
        c[network_mask] = np.minimum(c[network_mask], discount)
        p = astar(c, cells_of[a], cells_of[b], length_weight=0.25)
        if p is None:
            continue
        on = distance_to(network_mask, res) < 3.0
        for run in _new_runs(p.cells, on, int(15 / res)):
            add(run, "track", (a, b))
        if a not in connected:
            connected.append(a)
    # Footpaths: walkers tolerate slope, cut across between a hub and a random point.
    for _ in range(int(rng.integers(1, 3))):
        a = int(rng.integers(len(nodes)))
        for _try in range(30):
            q = rng.uniform(0.1, 0.9, size=2) * size
            if np.hypot(*(q - nodes[a])) > 0.4 * size and not water[_to_cell(q, res, n)]:
                break
        cw = np.where(cost < 1.0, 0.3 * cost + 0.2 * to_unit(smooth_noise(rng, slope.shape, res, 25.0)), 1.0)
        cw = cw.astype(np.float32)
        cw[network_mask] = np.minimum(cw[network_mask], 0.1)
        p = astar(cw, cells_of[a], snap_to_traversable(cw, _to_cell(q, res, n), radius=2.0 * n), length_weight=0.1)
        if p is None:
            continue
        on = distance_to(network_mask, res) < 3.0
        for run in _new_runs(p.cells, on, int(15 / res)):
            add(run, "path", (a, -1))
    return Network(ways, np.array(entries), np.array(hubs).reshape(-1, 2))


def way_rasters(ways: list[Way], shape: tuple[int, int], res: float) -> tuple[np.ndarray, np.ndarray]:
    """Distance (m) to the nearest way centreline and that way's index, on a ``res`` grid."""
    return nearest_line([w.xy for w in ways], shape, res)


def coarse_slope(height: np.ndarray, res: float, f: int) -> np.ndarray:
    """Slope (deg) of the f x f block-mean DEM: what a vehicle-sized planner cell feels."""
    h = block_mean(height, f)
    gy, gx = np.gradient(h, res * f)
    return np.degrees(np.arctan(np.hypot(gx, gy)))
