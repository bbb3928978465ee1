"""Line of sight on the costmap: which cells a straight segment touches, and routes whose segments are clear (no torch).

A route is planned as 8-connected grid cells but driven as straight segments between waypoints
a few metres apart; such a segment can cut the corner of a lethal block the grid path goes
around. :func:`segment_cells` lists every cell a segment touches (a closed supercover: cells it
only grazes at an edge or a corner count too), :func:`segment_clear` says whether all of them
are passable in the planner's sense (cost < ``lethal``; NaN, i.e. unknown, is not), and
:func:`clear_stations` adds grid-path vertices between waypoints until every segment is clear.

Coordinates are continuous (row, col) in cell units: cell (r, c) is the square
[r, r + 1] x [c, c + 1], its centre (r + 0.5, c + 0.5).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from lightning_trav.planning.costs import LETHAL

TOUCH_EPS = 1e-9  # cells: a segment this close to a cell's edge or corner touches it (rounding of reprojected points)


def blocked_cells(cost: np.ndarray, lethal: float = LETHAL) -> np.ndarray:
    """Boolean mask of the cells no route may enter: cost >= ``lethal`` or NaN (Nav2 254 lethal / 255 unknown).

    The planner's own rule (``planning.path.traversal_weights``), which is what
    ``runtime.constraints`` makes of lethal and unknown evidence.
    """
    return ~(np.asarray(cost) < lethal)


def segment_cells(a: tuple[float, float], b: tuple[float, float]) -> np.ndarray:
    """(K, 2) int rows/cols of every cell whose closed square the segment ``a``-``b`` touches.

    The segment is cut where it crosses a grid line; the cell of each piece (its midpoint) and
    every cell holding a cut point (two across an edge, four at a corner) are listed. A point
    within ``TOUCH_EPS`` of a grid line counts as on it, so a corner that rounding moved by
    1e-12 cells is still touched. Cells may lie off the grid (negative or beyond its size).
    """
    cells = _touched(float(a[0]), float(a[1]), float(b[0]), float(b[1]))
    r_min, c_min = cells[:, 0].min(), cells[:, 1].min()
    span = int(cells[:, 1].max() - c_min) + 1
    key = np.unique((cells[:, 0] - r_min) * span + (cells[:, 1] - c_min))  # one int per cell: unique on rows is slow
    return np.stack([key // span + r_min, key % span + c_min], axis=1)


def segment_clear(cost: np.ndarray, a: tuple[float, float], b: tuple[float, float], lethal: float = LETHAL) -> bool:
    """True when every cell the segment ``a``-``b`` touches is on the grid and passable (cost < ``lethal``)."""
    return bool(_clear(np.asarray(cost), float(a[0]), float(a[1]), float(b[0]), float(b[1]), float(lethal)))


@njit(cache=True, nogil=True)
def _touched(r0: float, c0: float, r1: float, c1: float) -> np.ndarray:
    """The cells of :func:`segment_cells`, with repeats (compiled: a route checks hundreds of segments)."""
    nr = int(math.floor(max(r0, r1)) - math.ceil(min(r0, r1)) + 1) if r0 != r1 else 0
    nc = int(math.floor(max(c0, c1)) - math.ceil(min(c0, c1)) + 1) if c0 != c1 else 0
    t = np.empty(2 + max(nr, 0) + max(nc, 0))
    t[0], t[1] = 0.0, 1.0
    n = 2
    for k in range(max(nr, 0)):  # where the segment crosses a row line, then a column line
        t[n] = (math.ceil(min(r0, r1)) + k - r0) / (r1 - r0)
        n += 1
    for k in range(max(nc, 0)):
        t[n] = (math.ceil(min(c0, c1)) + k - c0) / (c1 - c0)
        n += 1
    t = np.sort(np.minimum(np.maximum(t[:n], 0.0), 1.0))
    out = np.empty((4 * (2 * n - 1), 2), dtype=np.int64)
    m = 0
    for i in range(2 * n - 1):
        tt = t[i // 2] if i % 2 == 0 else 0.5 * (t[i // 2] + t[i // 2 + 1])  # cut points and piece midpoints
        r, c = r0 + tt * (r1 - r0), c0 + tt * (c1 - c0)
        for rr in (math.floor(r - TOUCH_EPS), math.floor(r + TOUCH_EPS)):
            for cc in (math.floor(c - TOUCH_EPS), math.floor(c + TOUCH_EPS)):
                out[m, 0], out[m, 1] = rr, cc
                m += 1
    return out[:m]


@njit(cache=True, nogil=True)
def _clear(cost: np.ndarray, r0: float, c0: float, r1: float, c1: float, lethal: float) -> bool:
    cells = _touched(r0, c0, r1, c1)
    h, w = cost.shape
    for i in range(cells.shape[0]):
        r, c = cells[i, 0], cells[i, 1]
        if r < 0 or c < 0 or r >= h or c >= w or not cost[r, c] < lethal:  # NaN (unknown) fails the test too
            return False
    return True


def clear_stations(
    vertices: np.ndarray, seg: np.ndarray, u: np.ndarray, cost: np.ndarray, lethal: float = LETHAL
) -> tuple[np.ndarray, np.ndarray]:
    """Stations (``seg``, ``u``) along a grid path with path vertices added where a segment would touch a blocked cell.

    ``vertices``: (N, 2) (row, col) of the path's cell centres; station i is
    ``vertices[seg[i]] + u[i] * (vertices[seg[i] + 1] - vertices[seg[i]])`` (``geo.polyline``
    ``chord_stations``/``point_at``), in path order. Between two stations whose segment is not
    clear, the farthest clear path vertex is kept, again from there, until the next station is
    reached (string pulling on the path between them). A piece that lies on one move of the
    path (between neighbouring cells) is the planner's own move and is kept as it is, so the
    result is never less safe than the grid path and at worst holds all its vertices there.
    Added vertices come back as (k, 0.0); the stations given are all kept, in order.
    """
    verts = np.asarray(vertices, dtype=np.float64)
    seg = np.asarray(seg, dtype=np.int64)
    u = np.asarray(u, dtype=np.float64)
    pts = _points(verts, seg, u)
    out_s, out_u = [int(seg[0])], [float(u[0])]
    for i in range(len(seg) - 1):
        if seg[i + 1] - seg[i] <= 1 and (seg[i + 1] == seg[i] or u[i + 1] == 0.0):
            pass  # both on one move of the path: nothing in between to add
        elif not segment_clear(cost, pts[i], pts[i + 1], lethal):
            for k in _pulled_vertices(verts, pts[i], int(seg[i]), pts[i + 1], int(seg[i + 1]), u[i + 1], cost, lethal):
                out_s.append(k)
                out_u.append(0.0)
        out_s.append(int(seg[i + 1]))
        out_u.append(float(u[i + 1]))
    return np.array(out_s, dtype=np.int64), np.array(out_u, dtype=np.float64)


def _points(verts: np.ndarray, seg: np.ndarray, u: np.ndarray) -> np.ndarray:
    nxt = np.minimum(seg + 1, len(verts) - 1)
    return verts[seg] + u[:, None] * (verts[nxt] - verts[seg])


def _pulled_vertices(verts: np.ndarray, a: np.ndarray, seg_a: int, b: np.ndarray, seg_b: int, u_b: float,
                     cost: np.ndarray, lethal: float) -> list[int]:
    """Indices of the path vertices to keep between station ``a`` (on move ``seg_a``) and station ``b``."""
    inner = [k for k in range(seg_a + 1, seg_b + 1 if u_b > 0.0 else seg_b)  # vertices strictly between a and b
             if not (np.array_equal(verts[k], a) or np.array_equal(verts[k], b))]  # a station at u = 1 is one
    chain = [a, *(verts[k] for k in inner), b]
    kept, cur, last = [], 0, len(chain) - 1
    while cur < last:
        nxt = last
        # consecutive chain points lie on one move of the path: always acceptable
        while nxt > cur + 1 and not segment_clear(cost, chain[cur], chain[nxt], lethal):
            nxt -= 1
        if nxt < last:
            kept.append(inner[nxt - 1])
        cur = nxt
    return kept
