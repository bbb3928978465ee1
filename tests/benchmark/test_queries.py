"""The benchmark plans only goal-directed queries: a drive that loops back is left out."""

from __future__ import annotations

import dataclasses

import numpy as np

from lightning_trav.benchmark.runner import RunConfig, queries
from lightning_trav.data.scene import list_scenes, load_scene


def test_looping_trajectories_are_not_queries(prepared_scenes) -> None:
    scene = load_scene(list_scenes(prepared_scenes)[0], with_rgb=False)
    x, y = scene.grid.cell_to_world(np.array([10, 10, 40, 40, 11]), np.array([10, 40, 40, 10, 10]))
    loop = {"id": "loop", "xy": np.stack([x, y], axis=1)}
    straight = {"id": "straight", "xy": np.stack([x[:2], y[:2]], axis=1)}
    scene = dataclasses.replace(scene, trajectories=[loop, straight])
    assert [q["id"] for q in queries(scene, RunConfig())] == ["straight"]
    assert [q["id"] for q in queries(scene, RunConfig(min_directness=0.0))] == ["loop", "straight"]
