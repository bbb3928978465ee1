"""The vectorised obstacle burn-in (``Replanner.add_obstacles``) against the per-point burn-in it replaced."""

from __future__ import annotations

import math

import numpy as np
import pytest
from lightning_trav_deploy.obstacles import TABLE_REACH
from lightning_trav_deploy.replanner import Replanner
from rasterio.crs import CRS

from lightning_trav.geo.crs import to_wgs84
from lightning_trav.geo.grid import SceneGrid

GRID = SceneGrid(CRS.from_epsg(32610), 500_000.0, 4_200_060.0, 0.5, 100, 120)  # 0.5 m cells: radii in half cells


def per_point_burn(cost: np.ndarray, rp: Replanner, x: np.ndarray, y: np.ndarray, radius: np.ndarray,
                   value: float, lonlat: bool = False) -> np.ndarray:
    """The burn-in as it was: one disk per point, each in its own window (the reference)."""
    cost = cost.copy()
    h, w = cost.shape
    for xi, yi, rad in zip(x.tolist(), y.tolist(), radius.tolist()):
        if not (rad > 0 and math.isfinite(rad) and math.isfinite(xi) and math.isfinite(yi)):
            continue
        try:
            r0, c0 = rp.to_cell(xi, yi, lonlat=lonlat)
        except Exception:  # noqa: BLE001 - off the map: skipped, as the node skipped it
            continue
        rc = rad / rp.res_m
        k = math.ceil(rc)
        ra, rb, ca, cb = max(0, r0 - k), min(h, r0 + k + 1), max(0, c0 - k), min(w, c0 + k + 1)
        rr, cc = np.mgrid[ra:rb, ca:cb]
        disk = np.hypot(rr - r0, cc - c0) <= rc + 0.5 * math.sqrt(2.0)
        win = cost[ra:rb, ca:cb]
        np.copyto(win, np.maximum(np.nan_to_num(win, nan=value), value), where=disk)
    return cost


def random_cloud(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """UTM points over and around the grid (some off it, some non-finite), radii from tiny to wide."""
    left, bottom, right, top = GRID.bounds
    x = rng.uniform(left - 5, right + 5, n)
    y = rng.uniform(bottom - 5, top + 5, n)
    radius = rng.choice([rng.uniform(0.01, 3.0, n), rng.uniform(3.0, 9.0, n)], axis=0, p=[0.7, 0.3])
    radius = np.where(rng.random(n) < 0.05, rng.choice([0.0, -1.0, np.nan, np.inf], n), radius)
    x[rng.random(n) < 0.02] = np.nan
    # a few points in a tight clump with different radii: one cell, several disks (the widest counts)
    x[:20], y[:20] = left + 20.1 + rng.uniform(0, 0.3, 20), bottom + 30.2 + rng.uniform(0, 0.3, 20)
    # and radii whose disk edge falls exactly on a diagonal neighbour's centre distance (sqrt 2 cells)
    radius[20:40] = 0.5 * math.sqrt(2.0) * GRID.res
    return x, y, radius


@pytest.mark.parametrize("seed", range(6))
def test_vectorised_burn_in_equals_the_per_point_burn_in(seed: int) -> None:
    rng = np.random.default_rng(seed)
    base = rng.uniform(0.0, 0.9, GRID.shape)
    base[rng.random(GRID.shape) < 0.05] = np.nan  # unknown cells take the obstacle's cost
    base[rng.random(GRID.shape) < 0.05] = 2.0  # costlier than the obstacle: kept
    value = [None, 0.95, 0.5][seed % 3]
    rp = Replanner(base, GRID)
    x, y, radius = random_cloud(rng, 400)
    want = per_point_burn(rp.cost, rp, x, y, radius, rp.lethal if value is None else value)
    burn = rp.add_obstacles(x, y, radius, cost=value)
    assert np.array_equal(rp.cost, want, equal_nan=True)
    on_map = GRID.contains_cell(*GRID.world_to_cell(np.nan_to_num(x, nan=-1e9), y))
    ok = np.isfinite(x) & np.isfinite(radius) & (radius > 0) & on_map
    assert (burn.burnt, burn.skipped) == (ok.sum(), (~ok).sum())
    assert burn.changed == int((~((rp.cost == base) | (np.isnan(rp.cost) & np.isnan(base)))).sum())
    assert rp.obstacles == [{"points": burn.burnt, "cells": rp.obstacles[0]["cells"], "cost": rp.obstacles[0]["cost"]}]


def test_a_dense_cloud_matches_too() -> None:
    """Thousands of points on a few radii: the disks are drawn by shifting the window, not cell by cell."""
    rng = np.random.default_rng(11)
    rp = Replanner(rng.uniform(0.0, 0.9, GRID.shape), GRID)
    left, bottom, right, top = GRID.bounds
    x, y = rng.uniform(left - 3, right + 3, 6000), rng.uniform(bottom - 3, top + 3, 6000)
    radius = rng.choice([0.3, 1.0, 2.6], 6000)
    want = per_point_burn(rp.cost, rp, x, y, radius, rp.lethal)
    rp.add_obstacles(x, y, radius)
    assert np.array_equal(rp.cost, want)


def test_wide_disks_and_lonlat_points_match_too() -> None:
    rng = np.random.default_rng(7)
    rp = Replanner(np.full(GRID.shape, 0.2), GRID)
    left, bottom, right, top = GRID.bounds
    e, n = rng.uniform(left, right, 30), rng.uniform(bottom, top, 30)
    radius = rng.uniform(0.5, 2.5 * TABLE_REACH * rp.res_m, 30)  # beyond the offset table: one window each
    lon, lat = to_wgs84(GRID.crs, e, n)
    want = per_point_burn(rp.cost, rp, lon, lat, radius, rp.lethal, lonlat=True)
    rp.add_obstacles(lon, lat, radius, lonlat=True)
    assert np.array_equal(rp.cost, want)


def test_one_obstacle_is_the_same_burn_as_a_cloud_of_one() -> None:
    rp, cloud = Replanner(np.full(GRID.shape, 0.2), GRID), Replanner(np.full(GRID.shape, 0.2), GRID)
    x, y = GRID.x0 + 30.3, GRID.y0 - 20.7
    changed = rp.add_obstacle(x, y, 2.0)
    assert changed == cloud.add_obstacles(np.array([x]), np.array([y]), 2.0).changed > 0
    assert np.array_equal(rp.cost, cloud.cost)
    assert rp.add_obstacle(x, y, 2.0) == 0  # burnt already: nothing changes
