"""Planar (N, 2) polylines: lengths, arc-length positions, resampling, sections and directness (no torch).

One implementation for the benchmark, the robot's waypoints, the trajectory builder and the
synthetic world. Coordinates are in any planar unit (scene CRS, metres, grid cells); lengths
come back in that unit. Inputs are used as given (no dtype conversion), so a result is the
same to the bit as the ``np.hypot(*np.diff(xy, axis=0).T)`` each caller used to compute.
"""

from __future__ import annotations

import math

import numpy as np


def segment_lengths(xy: np.ndarray) -> np.ndarray:
    """Length of each of the N-1 segments of an (N, 2) polyline (empty for fewer than 2 points)."""
    return np.hypot(*np.diff(np.asarray(xy), axis=0).T)


def cumulative_length(xy: np.ndarray) -> np.ndarray:
    """Arc length at each vertex, starting at 0 (the last value is the polyline's length)."""
    return np.r_[0.0, np.cumsum(segment_lengths(xy))]


def polyline_length(xy: np.ndarray) -> float:
    """Length of an (N, 2) polyline (0 for fewer than 2 points)."""
    return float(segment_lengths(xy).sum())


def directness(xy: np.ndarray) -> float:
    """Straight start-goal distance over polyline length (1 = straight, ~0 = a closed loop, 0 if no length)."""
    length = polyline_length(xy)
    return float(np.hypot(*(xy[-1] - xy[0]))) / length if length > 0 else 0.0


def section(xy: np.ndarray, s: np.ndarray, a: float, b: float) -> np.ndarray:
    """The part of a polyline between arc lengths ``a`` < ``b``, with interpolated end points.

    ``s`` is ``cumulative_length(xy)`` (passed in: callers cut many sections of one polyline).
    """
    inner = np.flatnonzero((s > a) & (s < b))
    ends = np.column_stack([np.interp([a, b], s, xy[:, 0]), np.interp([a, b], s, xy[:, 1])])
    return np.vstack([ends[:1], xy[inner], ends[1:]])


def resample_by_count(xy: np.ndarray, n: int) -> np.ndarray:
    """``n`` >= 2 points at equal arc-length spacing along a polyline of positive length, both ends kept."""
    return _resample(xy, cumulative_length(xy), n)


def resample_by_arclength(xy: np.ndarray, step: float) -> np.ndarray:
    """Points at equal arc-length spacing <= ``step`` along a polyline, both ends kept.

    A polyline of fewer than 2 points, or of zero length, gives its first point (a copy).
    """
    xy = np.asarray(xy, dtype=np.float64)
    if len(xy) < 2:
        return xy.copy()
    s = cumulative_length(xy)
    if s[-1] <= 0:
        return xy[:1].copy()
    return _resample(xy, s, max(2, math.ceil(s[-1] / step) + 1))


def _resample(xy: np.ndarray, s: np.ndarray, n: int) -> np.ndarray:
    """``n`` points at equal spacing of the arc lengths ``s`` (the vertices' cumulative length)."""
    t = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(t, s, xy[:, 0]), np.interp(t, s, xy[:, 1])], axis=1)


def resample_by_chord(xy: np.ndarray, spacing: float) -> np.ndarray:
    """Points along a polyline, each exactly ``spacing`` (straight line) from the previous one.

    Walks the polyline and drops a point where it leaves the circle of radius ``spacing`` around
    the last point, so a robot sees equal gaps even along an 8-connected staircase (where equal
    arc-length spacing gives shorter chords at the steps); the first and last points are kept
    (the last gap is <= ``spacing``).
    """
    xy = np.asarray(xy, dtype=np.float64)
    if spacing <= 0:
        raise ValueError(f"waypoint spacing must be positive, got {spacing}")
    if len(xy) < 2:
        return xy.copy()
    xy = drop_repeated_points(xy)  # repeated points would give zero-length segments
    if len(xy) < 2:
        return np.concatenate([xy, xy])
    return point_at(xy, *chord_stations(xy, spacing))


def drop_repeated_points(xy: np.ndarray) -> np.ndarray:
    """``xy`` without the points equal to the one before them (the first point always kept)."""
    xy = np.asarray(xy)
    if len(xy) < 2:
        return xy
    return xy[np.concatenate([[True], np.any(np.diff(xy, axis=0) != 0, axis=1)])]


def point_at(xy: np.ndarray, seg: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Points ``xy[seg] + u * (xy[seg + 1] - xy[seg])`` (a station with ``u == 0`` is the vertex itself)."""
    xy = np.asarray(xy, dtype=np.float64)
    seg, u = np.asarray(seg, dtype=np.int64), np.asarray(u, dtype=np.float64)
    nxt = np.minimum(seg + 1, len(xy) - 1)  # the last vertex is a station (seg = N - 1, u = 0)
    return xy[seg] + u[:, None] * (xy[nxt] - xy[seg])


def chord_stations(xy: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Where :func:`resample_by_chord`'s points lie: segment index and fraction along it.

    ``xy`` has at least 2 points and none equal to the one before it (:func:`drop_repeated_points`).
    Point i is ``point_at(xy, seg, u)[i]``; the first is (0, 0.0), the last (N - 1, 0.0). Callers
    that must add polyline vertices between points (deploy's line-of-sight repair) need the
    segments, not only the points.
    """
    # Plain floats: this loop runs once per segment and waypoint, numpy 2-vectors cost 10x more.
    px, py = xy[:, 0].tolist(), xy[:, 1].tolist()
    n = len(px)
    cx, cy = px[0], py[0]
    segs, us = [0], [0.0]
    seg, u0 = 0, 0.0
    r2 = float(spacing) * float(spacing)
    while True:
        hit = False
        for j in range(seg, n - 1):
            ex, ey = px[j + 1] - px[j], py[j + 1] - py[j]
            dx, dy = px[j] - cx, py[j] - cy
            qa, qb, qc = ex * ex + ey * ey, 2.0 * (dx * ex + dy * ey), dx * dx + dy * dy - r2
            disc = qb * qb - 4.0 * qa * qc
            if disc >= 0.0:
                u = (-qb + math.sqrt(disc)) / (2.0 * qa)  # where the segment leaves the circle
                lo = u0 if j == seg else 0.0
                if lo - 1e-12 <= u <= 1.0:
                    seg, u0, hit = j, max(u, lo), True
                    break
        if not hit:
            break
        cx, cy = px[seg] + u0 * (px[seg + 1] - px[seg]), py[seg] + u0 * (py[seg + 1] - py[seg])
        segs.append(seg)
        us.append(u0)
    if math.hypot(px[-1] - cx, py[-1] - cy) > 1e-9 * spacing:
        segs.append(n - 1)
        us.append(0.0)
    return np.array(segs, dtype=np.int64), np.array(us, dtype=np.float64)
