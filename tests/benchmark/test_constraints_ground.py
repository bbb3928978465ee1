"""Hard constraints on the ground model: a steep bank and a wall are lethal, a forest on flat ground is not."""

from __future__ import annotations

import argparse
import logging

import numpy as np
import pytest

from lightning_trav import InputError
from lightning_trav.runtime.constraints import (
    RECORDED_BEFORE_GROUND,
    Constraints,
    add_constraint_args,
    constraint_masks,
    constraints_from_args,
)
from tests.helpers.scenes import ground_model_rasters

N = 40
RES = 1.0
BANK = (slice(0, 12), slice(6, 9))  # interior of the 35 degree bank (cols 5..9 rise)
WALL = (slice(14, 26), slice(19, 21))  # both sides of the 2 m wall at col 20
FOREST = (slice(29, 40), slice(0, N))


def _terrain_scene() -> dict[str, np.ndarray]:
    """Flat ground with a 35 degree bank (rows 0-11), a 2 m wall (rows 14-25) and a forest (rows 29-39).

    The forest stands on flat ground: 15 m trees, whose all-returns height (the old ``height``)
    jumps by metres between cells and whose fitted-plane slope is steep.
    """
    rng = np.random.default_rng(0)
    dtm = np.full((N, N), 100.0)
    rise = np.tan(np.radians(35.0)) * RES
    dtm[:12, 5:10] += rise * np.arange(1, 6)
    dtm[:12, 10:] += rise * 5
    dtm[14:26, 20:] += 2.0
    chm = np.zeros((N, N))
    chm[28:, :] = 15.0
    ground = ground_model_rasters(dtm, chm, RES)
    height = dtm.copy()
    height[28:, :] += rng.uniform(0.0, 10.0, (N - 28, N))  # canopy and shrubs in the mean of all returns
    slope = np.zeros((N, N))
    slope[28:, :] = np.radians(rng.uniform(20.0, 70.0, (N - 28, N)))
    z = np.zeros((N, N), np.uint8)
    return {**ground, "height": height, "slope": slope, "valid": np.ones((N, N), np.uint8), "osm_water": z,
            "osm_road": z, "osm_track": z, "osm_path": z}


def test_bank_and_wall_are_lethal_and_a_flat_forest_is_not():
    r = _terrain_scene()
    lethal = constraint_masks(r, Constraints(), "terrain_scene").lethal
    assert lethal[BANK].all() and lethal[WALL].all()
    assert not lethal[FOREST].any()
    assert not lethal[:, :4].any() and not lethal[16:24, 23:].any()  # flat ground and the top of the wall


def test_the_returns_path_sees_the_forest_as_a_wall():
    """Why the ground model: the same limits on all returns make the forest lethal."""
    c = Constraints(terrain="returns")
    lethal = constraint_masks(_terrain_scene(), c).lethal
    assert lethal[FOREST].mean() > 0.5


def test_an_old_scene_skips_the_ground_checks_and_names_the_missing_raster(caplog):
    r = {k: v for k, v in _terrain_scene().items() if k in ("height", "slope", "valid", "osm_water")}
    with caplog.at_level(logging.WARNING, logger="lightning_trav.runtime.constraints"):
        lethal = constraint_masks(r, Constraints(), "old_scene_7").lethal
    assert not lethal.any()  # slope/step on all returns would mark the forest: nothing is applied
    text = caplog.text
    assert "old_scene_7" in text and "ground_slope.tif" in text and "ground_step.tif" in text
    assert "water_evidence.tif" in text
    assert Constraints().needs() == ["ground_slope", "ground_step", "water_evidence"]
    assert Constraints(terrain="returns").needs() == ["slope", "height", "water_evidence"]


def test_water_evidence_is_lethal_except_under_a_mapped_way():
    r = _terrain_scene()
    ev = np.zeros((N, N), np.float32)
    ev[30:36, 10:14] = 0.9  # a pond the OSM does not map
    ev[30:36, 20:24] = 0.1  # wet-looking ground, below the threshold
    track = np.zeros((N, N), np.uint8)
    track[32, :] = 1
    r.update(water_evidence=ev, osm_track=track)
    lethal = constraint_masks(r, Constraints()).lethal
    pond = ev >= Constraints().water_evidence_min
    np.testing.assert_array_equal(lethal[30:36, 8:26], (pond & (track == 0))[30:36, 8:26])
    assert not constraint_masks(r, Constraints(water_evidence_min=None)).lethal[30:36].any()
    assert not constraint_masks(r, Constraints(water=False)).lethal[30:36].any()


def test_thresholds_recorded_before_the_ground_model_keep_their_meaning():
    old = {"water": True, "water_crossings": True, "max_slope_deg": None, "max_step_m": 0.8, "no_lidar": "free",
           "dilate_cells": 0}
    assert set(old) == RECORDED_BEFORE_GROUND
    c = Constraints.from_dict(old)
    assert (c.terrain, c.water_evidence_min, c.max_step_m, c.max_slope_deg) == ("returns", None, 0.8, None)
    assert Constraints.from_dict({"max_step_m": 0.8}).terrain == "ground"  # a config overlay: the defaults
    assert Constraints.from_dict(Constraints().to_dict()) == Constraints()
    with pytest.raises(InputError, match="terrain"):
        Constraints(terrain="lidar")
    with pytest.raises(InputError, match="water_evidence_min"):
        Constraints(water_evidence_min=1.5)


def test_flags_set_the_terrain_and_the_water_evidence():
    p = argparse.ArgumentParser()
    add_constraint_args(p)
    c = constraints_from_args(p.parse_args(["--terrain", "returns", "--water-evidence-min", "off"]))
    assert (c.terrain, c.water_evidence_min) == ("returns", None)
    assert constraints_from_args(p.parse_args(["--water-evidence-min", "0.7"])).water_evidence_min == 0.7
