"""One source for the planner's settings: the planners' defaults are PlannerSettings', typed errors."""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from lightning_trav import InputError
from lightning_trav.planning import (
    DEFAULTS,
    EndpointOccupied,
    PlannerSettings,
    astar,
    dijkstra_field,
    distinct_alternatives,
    path_cost,
    plan_routes,
    plan_with,
    snap_to_traversable,
    yen_k_shortest,
)


@pytest.mark.parametrize("fn", [astar, yen_k_shortest, distinct_alternatives, dijkstra_field, path_cost,
                                snap_to_traversable, plan_with])
def test_every_planner_default_is_the_settings_default(fn) -> None:
    params = inspect.signature(fn).parameters
    for name, value in DEFAULTS.to_dict().items():
        if name in params and params[name].default is not inspect.Parameter.empty:
            assert params[name].default == value, (fn.__name__, name)


def test_plan_with_is_plan_routes_with_the_settings() -> None:
    rng = np.random.default_rng(3)
    cost = rng.uniform(0.0, 0.6, (30, 40))
    cost[5:25, 18] = 1.0
    s = PlannerSettings(k=3, length_weight=0.1, buffer=4.0, max_stretch=0.8)
    got = plan_with(cost, (15, 2), (15, 37), s)
    want = plan_routes(cost, (15, 2), (15, 37), 3, "distinct", length_weight=0.1, buffer=4.0, max_stretch=0.8)
    assert len(got) == len(want) >= 2
    for a, b in zip(got, want):
        np.testing.assert_array_equal(a.cells, b.cells)
        assert a.cost == b.cost
    exact = plan_with(cost, (15, 2), (15, 37), PlannerSettings(k=3, mode="exact"))
    assert [p.cost for p in exact] == [p.cost for p in yen_k_shortest(cost, (15, 2), (15, 37), 3)]


@pytest.mark.parametrize("bad", [{"mode": "fast"}, {"k": 0}, {"length_weight": -1.0}, {"lethal": 0.0},
                                 {"snap_radius_m": float("nan")}, {"alt_cells": 0}, {"alt_cells": 2.5e6}])
def test_bad_settings_are_input_errors(bad) -> None:
    with pytest.raises(InputError):
        PlannerSettings(**bad)


def test_an_occupied_endpoint_is_a_typed_input_error() -> None:
    cost = np.ones((5, 5))
    with pytest.raises(EndpointOccupied, match="no traversable cell"):
        snap_to_traversable(cost, (2, 2), 1.5, name="goal")
    assert issubclass(EndpointOccupied, InputError)
