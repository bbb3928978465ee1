"""geo/polyline.py: exact lengths, arc-length positions, sections, resampling and directness on hand-computed lines."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lightning_trav.geo.polyline import (
    cumulative_length,
    directness,
    polyline_length,
    resample_by_arclength,
    resample_by_chord,
    resample_by_count,
    section,
    segment_lengths,
)

# a 3-4-5 leg then 6 north: length 11, start-goal distance sqrt(3^2 + 10^2)
BENT = np.array([[0.0, 0.0], [3.0, 4.0], [3.0, 10.0]])
# an 8-connected staircase: unit steps east and north
STAIR = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [2.0, 1.0], [2.0, 2.0]])


def test_lengths_of_a_bent_line() -> None:
    np.testing.assert_array_equal(segment_lengths(BENT), [5.0, 6.0])
    np.testing.assert_array_equal(cumulative_length(BENT), [0.0, 5.0, 11.0])
    assert polyline_length(BENT) == 11.0
    assert directness(BENT) == pytest.approx(math.sqrt(109.0) / 11.0, abs=1e-15)


def test_degenerate_lines() -> None:
    one = np.array([[1.0, 2.0]])
    assert polyline_length(one) == 0.0
    assert segment_lengths(one).shape == (0,)
    np.testing.assert_array_equal(cumulative_length(one), [0.0])
    assert directness(one) == 0.0
    assert directness(np.array([[0.0, 0.0], [4.0, 0.0], [0.0, 0.0]])) == 0.0  # a closed loop
    np.testing.assert_array_equal(resample_by_arclength(one, 1.0), one)
    np.testing.assert_array_equal(resample_by_arclength(np.array([[1.0, 1.0], [1.0, 1.0]]), 1.0), [[1.0, 1.0]])


def test_section_interpolates_its_ends() -> None:
    xy = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
    np.testing.assert_array_equal(section(xy, cumulative_length(xy), 5.0, 15.0), [[5, 0], [10, 0], [10, 5]])
    np.testing.assert_array_equal(section(xy, cumulative_length(xy), 0.0, 20.0), xy)
    np.testing.assert_array_equal(section(xy, cumulative_length(xy), 1.0, 2.0), [[1, 0], [2, 0]])


def test_resample_by_arclength_spacing_at_most_step() -> None:
    # 11 / 4 -> 3 gaps of 11/3 (<= 4), both ends kept
    want = [[0, 0], [3 * 11 / 15, 4 * 11 / 15], [3, 4 + 7 / 3], [3, 10]]
    np.testing.assert_allclose(resample_by_arclength(BENT, 4.0), want, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(resample_by_arclength(BENT, 11.0), [[0, 0], [3, 10]])
    np.testing.assert_array_equal(resample_by_arclength(BENT, 100.0), [[0, 0], [3, 10]])


def test_resample_by_count() -> None:
    corner = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]])
    np.testing.assert_array_equal(resample_by_count(corner, 3), corner)
    np.testing.assert_array_equal(resample_by_count(corner, 5), [[0, 0], [1, 0], [2, 0], [2, 1], [2, 2]])


def test_chord_and_arclength_resampling_differ_on_a_staircase() -> None:
    # equal straight-line gaps: the circle of radius sqrt(2) leaves the stair at its corners
    np.testing.assert_allclose(resample_by_chord(STAIR, math.sqrt(2.0)), [[0, 0], [1, 1], [2, 2]], atol=1e-12)
    # equal arc length: 4 / sqrt(2) -> 3 gaps of 4/3 along the stair, chords not equal
    arc = resample_by_arclength(STAIR, math.sqrt(2.0))
    np.testing.assert_allclose(arc, [[0, 0], [1, 1 / 3], [5 / 3, 1], [2, 2]], atol=1e-12)
    chords = segment_lengths(arc)
    assert chords.max() - chords.min() > 0.1


def test_resample_by_chord_ends_and_errors() -> None:
    line = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 5.0]])  # a repeated point
    np.testing.assert_allclose(resample_by_chord(line, 2.0), [[0, 0], [0, 2], [0, 4], [0, 5]], atol=1e-12)
    np.testing.assert_array_equal(resample_by_chord(np.array([[1.0, 1.0], [1.0, 1.0]]), 2.0), [[1, 1], [1, 1]])
    with pytest.raises(ValueError, match="spacing must be positive"):
        resample_by_chord(line, 0.0)
