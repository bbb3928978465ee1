"""The vehicle-trace filter: which GPS traces are driving in the scene (``filter_traces``).

Thresholds in ``TraceFilterConfig``, defaults given here:

0. traces without usable timestamps are rejected with the reason (``time_issue`` from the
   reader; timestamps that go backwards or all fall within one second, e.g. a device that logs
   a constant date, are "broken timestamps");
1. duplicate-time points merged; the trace split at time gaps (> 120 s) and at GPS jumps (a step
   implying > 70 m/s);
2. stops cut out: at least 20 s within 10 m of one place (slower than 0.5 m/s; stay-point
   detection, robust to GPS jitter), keeping the points where the vehicle arrived and left;
3. each *activity* classified as a whole by its time-weighted median moving speed (speed over a
   10 s window; stops and points slower than 0.5 m/s left out, so standing is never walking):
   below 2.0 m/s (7.2 km/h) it is walking, above 40 m/s not a ground vehicle. An activity is the
   traces of one file that follow each other with gaps under 30 min -- one outing that a logger
   split into tracks (Garmin "ACTIVE LOG #2", ...); traces that overlap in time or lie hours
   apart (other drivers, other days) are separate. So a walk's short fast stretch (a lift, a
   ride back) is not taken as driving; ``classify_by="trace"`` judges each trace alone;
4. clipped to the scene footprint: in-scene pieces of >= 200 m are kept, the rest reported.

Every trace that yields nothing is returned in ``dropped`` as {"file", "name", "reason"}.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from lightning_trav.data.raw.runs import true_runs
from lightning_trav.data.raw.trace_read import Trace, geodesic_distance, step_lengths
from lightning_trav.geo.crs import transformer
from lightning_trav.geo.grid import SceneGrid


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


def window_speed(trace: Trace, window_s: float) -> np.ndarray:
    """Speed (m/s) at each point: displacement between the points window_s/2 before and after."""
    t, n = trace.t, len(trace)
    if n < 2:
        return np.zeros(n)
    i = np.arange(n)
    j = np.minimum(np.searchsorted(t, t - window_s / 2, side="left"), np.maximum(i - 1, 0))
    k = np.maximum(np.searchsorted(t, t + window_s / 2, side="right") - 1, np.minimum(i + 1, n - 1))
    d = geodesic_distance(trace.lon[j], trace.lat[j], trace.lon[k], trace.lat[k])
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
    dist = step_lengths(tr.lon, tr.lat)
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
            for s, e in true_runs(stop_mask(p, cfg.stop_radius_m, cfg.stationary_min_s)):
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
    return [_subset(trace, np.arange(s, e)) for s, e in true_runs(inside)]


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

