"""Motion along a planned line: speed profile, stops, 1 Hz GPS fixes with correlated error.

Vehicles cruise at the driver's speed, slow for bends (lateral acceleration limit) and rough
ground (cost), accelerate from and brake to rest at the ends, and may stop a while (zero speed
with GPS jitter). Walkers keep ~1.2 m/s with gait variation. The GPS error is AR(1) per axis
(``gps_sigma_m``, correlation ``gps_tau_s``) plus a small white part; a few fixes drop out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lightning_trav.geo.polyline import resample_by_arclength, segment_lengths
from lightning_trav.synth.drivers import Driver
from lightning_trav.synth.geometry import offset_polyline

HZ = 1.0


@dataclass
class Fixes:
    """Timed GPS fixes of one trace: ``t`` seconds from its start, ``xy`` noisy local metres."""

    t: np.ndarray
    xy: np.ndarray
    xy_true: np.ndarray
    stops: list[dict]


def _moving_average(a: np.ndarray, k: int) -> np.ndarray:
    if k <= 1 or len(a) < 3:
        return a
    k = min(k, len(a))
    pad = np.pad(a, (k // 2, k - 1 - k // 2), mode="edge")
    return np.convolve(pad, np.ones(k) / k, mode="valid")


def gps_error(rng: np.random.Generator, n: int, sigma: float, tau: float) -> np.ndarray:
    """(n, 2) AR(1) error with stationary std ``sigma`` and correlation time ``tau`` (s at 1 Hz)."""
    phi = np.exp(-1.0 / (tau * HZ))
    e = np.empty((n, 2))
    e[0] = rng.standard_normal(2) * sigma
    w = rng.standard_normal((n, 2)) * sigma * np.sqrt(1 - phi * phi)
    for i in range(1, n):
        e[i] = phi * e[i - 1] + w[i]
    return e + rng.standard_normal((n, 2)) * 0.25


def speed_profile(rng: np.random.Generator, p: np.ndarray, cost_at: np.ndarray, drv: Driver,
                  walking: bool) -> np.ndarray:
    """Speed (m/s) at each 1 m-spaced point of ``p``."""
    n = len(p)
    if walking:
        v = drv.cruise_mps * (1 + 0.12 * _moving_average(rng.standard_normal(n), 9))
        return np.clip(v, 0.6, 2.0)
    h = np.unwrap(np.arctan2(*np.gradient(p, axis=0)[:, ::-1].T))
    kappa = np.abs(_moving_average(np.gradient(h), 7))  # rad per metre
    v_bend = np.sqrt(drv.lat_accel / np.maximum(kappa, 1e-4))
    v_rough = drv.cruise_mps * (1.0 - 0.5 * np.clip(cost_at, 0, 1))
    v = np.minimum(np.minimum(v_bend, v_rough), drv.cruise_mps)
    v = np.maximum(v, 3.0)
    v = _moving_average(v, 25)  # drivers anticipate: speed changes are spread over ~25 m
    s = np.arange(n, dtype=float)
    ramp = np.sqrt(np.clip(np.minimum(s, s[-1] - s) * 2 * 1.2, 0, None))  # 1.2 m/s^2 from/to rest
    return np.clip(np.minimum(v, np.maximum(ramp, 1.0)), 1.0, None)


def drive(
    rng: np.random.Generator, xy: np.ndarray, cost_at, drv: Driver, kind: str, stop_prob: float = 0.3
) -> Fixes:
    """Timed noisy fixes along ``xy`` (local metres); ``cost_at(points) -> cost`` for slowdowns."""
    if kind == "stationary":
        n = int(rng.uniform(180, 600))
        true = np.repeat(xy[:1], n, axis=0)
        t = np.arange(n, dtype=float) / HZ
        return Fixes(t, true + gps_error(rng, n, drv.gps_sigma_m, drv.gps_tau_s), true, [])
    walking = kind == "walking"
    p = resample_by_arclength(xy, 1.0)
    if not walking and len(p) > 3:
        wander = _moving_average(rng.standard_normal(len(p)), 30) * 1.5
        p = offset_polyline(p, drv.lateral_offset_m + 0.3 * wander)
    v = speed_profile(rng, p, cost_at(p), drv, walking)
    ds = segment_lengths(p)
    t_node = np.r_[0.0, np.cumsum(ds / (0.5 * (v[1:] + v[:-1])))]
    stops = []
    if not walking and rng.random() < stop_prob and len(p) > 200:
        for _ in range(int(rng.integers(1, 3))):
            i = int(rng.integers(50, len(p) - 50))
            dur = float(rng.uniform(20.0, 120.0))
            stops.append({"index": i, "t": 0.0, "duration_s": round(dur, 1), "xy": p[i].round(2).tolist()})
    stops = list({st["index"]: st for st in stops}.values())  # one stop per node
    for st in stops:  # start time = undelayed arrival + all earlier stops
        st["t"] = round(float(t_node[st["index"]]) + sum(o["duration_s"] for o in stops if o["index"] < st["index"]), 1)
    # Insert each stop as a repeated node (zero speed) and delay everything after it; going
    # from the last stop backwards keeps the earlier indices valid.
    for st in sorted(stops, key=lambda d: -d["index"]):
        i = st.pop("index")
        p = np.vstack([p[: i + 1], p[i : i + 1], p[i + 1 :]])
        t_node = np.r_[t_node[: i + 1], t_node[i] + st["duration_s"], t_node[i + 1 :] + st["duration_s"]]
    t = np.arange(0.0, t_node[-1], 1.0 / HZ)
    true = np.stack([np.interp(t, t_node, p[:, 0]), np.interp(t, t_node, p[:, 1])], axis=1)
    noisy = true + gps_error(rng, len(t), drv.gps_sigma_m, drv.gps_tau_s)
    keep = rng.random(len(t)) > 0.01  # occasional lost fixes
    if rng.random() < 0.2 and len(t) > 60:
        g0 = int(rng.integers(10, len(t) - 30))
        keep[g0 : g0 + int(rng.integers(4, 15))] = False  # a tunnel of trees: a short outage
    keep[0] = keep[-1] = True
    return Fixes(t[keep], noisy[keep], true[keep], stops)
