"""The vehicle-trace filter: walking, stops, speed limits, gaps and jumps, scene clipping, activities."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from lightning_trav.data.raw.traces import (
    Trace,
    TraceFilterConfig,
    augment_trajectories,
    filter_traces,
    read_traces,
)
from lightning_trav.geo.crs import from_wgs84, to_wgs84
from tests.helpers.gps_traces import (
    CRS,
    GRID,
    T0,
    X0,
    Y0,
    drive,
    utm_grid_for,
)


def test_vehicle_kept_walking_dropped() -> None:
    car = drive([(X0 + 100, Y0 + 100), (X0 + 1800, Y0 + 100), (X0 + 1800, Y0 + 1200)], 7.0, name="car", noise=3.0)
    walk = drive([(X0 + 100, Y0 + 300), (X0 + 1500, Y0 + 300)], 1.3, name="walk", noise=3.0, seed=4)
    bike_slow = drive([(X0 + 100, Y0 + 600), (X0 + 1500, Y0 + 600)], 1.9, name="slow", seed=5)
    kept, dropped = filter_traces([car, walk, bike_slow], GRID)
    assert [k.name for k in kept] == ["car"] and len(kept[0]) == len(car)
    reasons = {d["name"]: d["reason"] for d in dropped}
    assert set(reasons) == {"walk", "slow"} and all(r.startswith("walking speed") for r in reasons.values())
    # thresholds are configurable
    kept, _ = filter_traces([bike_slow], GRID, TraceFilterConfig(min_vehicle_speed=1.5))
    assert [k.name for k in kept] == ["slow"]


def test_stationary_stop_is_cut_out() -> None:
    tr = drive([(X0 + 100, Y0 + 100), (X0 + 1700, Y0 + 100)], 8.0, stop_at=800.0, stop_s=120.0, noise=1.5)
    kept, dropped = filter_traces([tr], GRID)
    assert not dropped and len(kept) == 1
    k = kept[0]
    removed = len(tr) - len(k)
    assert 118 <= removed <= 121  # the 120 s stop minus the points where it arrived and left
    dts = np.diff(k.t)
    assert dts.max() >= 100  # the cut: the trace jumps over the stop's duration
    assert np.sum(dts > 1.5) == 1  # and nowhere else
    # a short pause is not a stop
    tr2 = drive([(X0 + 100, Y0 + 100), (X0 + 1700, Y0 + 100)], 8.0, stop_at=800.0, stop_s=8.0, noise=1.5)
    assert len(filter_traces([tr2], GRID)[0][0]) == len(tr2)


def _stops_drive(waypoints: list[tuple[float, float]], speed: float, stops_at: list[float], stop_s: float,
                 noise: float = 1.5, seed: int = 0) -> Trace:
    """Like ``_drive``, with a stop of ``stop_s`` seconds at each distance in ``stops_at``."""
    rng = np.random.default_rng(seed)
    wp = np.asarray(waypoints, dtype=float)
    s = np.r_[0.0, np.cumsum(np.hypot(*np.diff(wp, axis=0).T))]
    dists, d, todo = [], 0.0, sorted(stops_at)
    while d <= s[-1]:
        dists.append(d)
        if todo and d >= todo[0]:
            dists.extend([d] * int(stop_s))
            todo.pop(0)
        d += speed
    dists = np.array(dists)
    x = np.interp(dists, s, wp[:, 0]) + rng.normal(0, noise, len(dists))
    y = np.interp(dists, s, wp[:, 1]) + rng.normal(0, noise, len(dists))
    lon, lat = to_wgs84(CRS, x, y)
    return Trace("van.gpx", "van", np.asarray(lon), np.asarray(lat), T0 + np.arange(len(dists), dtype=float))


def test_car_standing_most_of_its_time_is_kept() -> None:
    # A delivery van: 1.6 km at 8 m/s (200 s moving) and three stops of 150 s (450 s standing,
    # 69 % of its time). Standing is not walking: the median speed is over moving time only.
    van = _stops_drive([(X0 + 100, Y0 + 100), (X0 + 1700, Y0 + 100)], 8.0, [400.0, 900.0, 1300.0], 150.0)
    assert 3 * 150 / (van.t[-1] - van.t[0]) > 0.6
    kept, dropped = filter_traces([van], GRID)
    assert not dropped and len(kept) == 1
    assert 3 * 145 <= len(van) - len(kept[0]) <= 3 * 151  # the stops are cut out, the driving kept
    # the same van logged with GPS drift while standing (a few m/s jitter steps) is still a car
    drift = _stops_drive([(X0 + 100, Y0 + 100), (X0 + 1700, Y0 + 100)], 8.0, [400.0, 900.0, 1300.0], 150.0,
                         noise=3.0, seed=1)
    assert [k.name for k in filter_traces([drift], GRID)[0]] == ["van"]


def test_too_fast_for_a_ground_vehicle_is_dropped() -> None:
    plane = drive([(X0 + 100, Y0 + 100), (X0 + 1900, Y0 + 1900)], 55.0, name="plane", noise=2.0)
    car = drive([(X0 + 100, Y0 + 300), (X0 + 1900, Y0 + 300)], 30.0, name="fast car", noise=2.0)
    kept, dropped = filter_traces([plane, car], GRID)
    assert [k.name for k in kept] == ["fast car"]
    (d,) = dropped
    assert d["name"] == "plane" and d["reason"].startswith("too fast for a ground vehicle")
    assert "55." in d["reason"] or "54." in d["reason"]  # the measured median is reported
    kept, _ = filter_traces([plane], GRID, TraceFilterConfig(max_vehicle_speed=60.0))
    assert [k.name for k in kept] == ["plane"]


def test_scene_clipping_gaps_and_jumps() -> None:
    outside = drive([(X0 - 5000, Y0 - 5000), (X0 - 3000, Y0 - 5000)], 8.0, name="far")
    crossing = drive([(X0 - 800, Y0 + 1000), (X0 + 1000, Y0 + 1000)], 8.0, name="cross", noise=0.0)
    short = drive([(X0 - 500, Y0 + 500), (X0 + 100, Y0 + 500)], 8.0, name="edge")
    kept, dropped = filter_traces([outside, crossing, short], GRID)
    reasons = {d["name"]: d["reason"] for d in dropped}
    assert reasons["far"] == "outside the scene" and reasons["edge"].startswith("too short in the scene")
    (k,) = kept
    x, _ = from_wgs84(CRS, k.lon, k.lat)
    left, _, right, _ = GRID.bounds
    assert x.min() >= left and x.max() < right and k.length_m == pytest.approx(1000.0, abs=10.0)
    # a 10-minute gap or a GPS jump splits the trace into pieces
    tr = drive([(X0 + 100, Y0 + 100), (X0 + 1900, Y0 + 100)], 8.0, noise=0.0)
    tr.t = tr.t.copy()
    tr.t[100:] += 600.0
    tr.lon = tr.lon.copy()
    tr.lon[180] += 0.02  # ~1.5 km off for one fix
    kept, _ = filter_traces([tr], GRID)
    assert len(kept) == 3 and all(np.diff(k.t).max() < 60 for k in kept)
    assert all(np.abs(k.lon - tr.lon[180]).min() > 1e-3 for k in kept)  # the jumped fix is gone


def test_degenerate_traces_get_reasons() -> None:
    lon, lat = to_wgs84(CRS, np.array([X0 + 500, X0 + 1000, X0 + 1500]), np.full(3, Y0 + 500))
    gaps = Trace("f.gpx", "gaps", np.asarray(lon), np.asarray(lat), T0 + np.array([0.0, 1000.0, 2000.0]))
    lon, lat = to_wgs84(CRS, np.array([X0 + 500, X0 + 501, X0 + 502]), np.full(3, Y0 + 500))
    still = Trace("g.gpx", "still", np.asarray(lon), np.asarray(lat), T0 + np.array([0.0, 100.0, 200.0]))
    one = Trace("h.gpx", "one", np.asarray(lon[:1]), np.asarray(lat[:1]), T0 + np.zeros(1))
    kept, dropped = filter_traces([gaps, still, one], GRID)
    reasons = {d["name"]: d["reason"] for d in dropped}
    assert not kept and reasons["gaps"].startswith("no usable piece")
    assert reasons["still"].startswith("stationary") and reasons["one"] == "fewer than 2 timed points"


def test_activity_classification() -> None:
    # one recording split in two: a long walk, then 10 min later a short fast stretch -> walking
    walk = drive([(X0 + 100, Y0 + 100), (X0 + 1200, Y0 + 100)], 1.2, name="walk", file="hike.gpx")
    ride = drive([(X0 + 100, Y0 + 800), (X0 + 1200, Y0 + 800)], 6.0, name="ride", file="hike.gpx")
    ride.t = ride.t + (walk.t[-1] - ride.t[0]) + 600.0
    kept, dropped = filter_traces([walk, ride], GRID)
    assert not kept and {d["name"] for d in dropped} == {"walk", "ride"}
    kept, _ = filter_traces([walk, ride], GRID, TraceFilterConfig(classify_by="trace"))
    assert [k.name for k in kept] == ["ride"]
    # the same two hours apart, overlapping in time, or in different files: separate activities
    for shift, file in ((7200.0, "hike.gpx"), (-(walk.t[-1] - walk.t[0]) / 2 - 600.0, "hike.gpx"), (0.0, "car.gpx")):
        other = Trace(file, "ride", ride.lon, ride.lat, ride.t + shift)
        kept, dropped = filter_traces([walk, other], GRID)
        assert [k.name for k in kept] == ["ride"] and [d["name"] for d in dropped] == ["walk"], shift


@pytest.mark.real
def test_real_gpx_car_kept_hikes_dropped(real_data: Path) -> None:
    gpx = real_data / "gpx"
    car = read_traces(gpx / "around-visnjan-with-car.gpx")
    grid = utm_grid_for(car)
    assert grid.crs.to_epsg() == 32633
    kept, dropped = filter_traces(car, grid)
    assert not dropped and len(kept) == 1 and kept[0].length_m > 2500
    trajs = augment_trajectories(kept, grid, np.random.default_rng(0))
    assert trajs and all(200 - 1e-6 <= t.length_m <= 1500 + 1e-6 for t in trajs)
    for hike in ("cerknicko-jezero.gpx", "korita-zbevnica.gpx"):
        traces = read_traces(gpx / hike)
        kept, dropped = filter_traces(traces, utm_grid_for(traces))
        assert not kept, hike
        assert any(d["reason"].startswith("walking speed") for d in dropped), hike
        assert all(d["reason"].startswith(("walking speed", "no timestamps")) for d in dropped), dropped

