"""Pair-valued options take negative coordinates as typed: ``--goal -33.8,151.2`` (southern / western hemisphere)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from lightning_trav_deploy.onboard import PAIR_OPTIONS, build_parser
from lightning_trav_deploy.onboard import cli as onboard_cli
from rasterio.crs import CRS

from lightning_trav import InputError
from lightning_trav.cli.pair_args import join_pair_values, parse_pair
from lightning_trav.geo.crs import to_wgs84
from lightning_trav.geo.grid import SceneGrid


def parsed(*argv: str):
    """The onboard CLI's arguments after the pair pre-pass."""
    return build_parser().parse_args(join_pair_values(["--model", "m", "--scene", "s", "--out", "o", *argv],
                                                      PAIR_OPTIONS))


def test_negative_pairs_are_values() -> None:
    assert parsed("--goal", "-33.8,151.2").goal == "-33.8,151.2"  # southern latitude
    assert parsed("--goal", "40.4,-3.7").goal == "40.4,-3.7"  # western longitude (worked before too)
    assert parsed("--goal", "-33.4,-70.6", "--start", "-33.5,-70.7").start == "-33.5,-70.7"  # both negative
    assert parsed("--goal=-33.8,151.2").goal == "-33.8,151.2"  # the = form still works
    assert parsed("--goal-utm", "-1.5e3,-2.5").goal_utm == "-1.5e3,-2.5"  # a local CRS west/south of its origin
    assert parsed("--start-utm", "-.5,3", "--map-origin-utm", "-10,-20").map_origin_utm == "-10,-20"
    assert parsed("--goal", "-33.8,", "151.2").goal == "-33.8,151.2"  # a space typed after the comma
    assert parse_pair(parsed("--goal", "-33.8,151.2").goal, "--goal") == (-33.8, 151.2)


def test_abbreviated_pair_options_take_negative_values() -> None:
    assert parsed("--map-origin", "-10,-20").map_origin_utm == "-10,-20"  # argparse's unique-prefix abbreviation
    assert parsed("--goal-u", "-1.5e3,-2.5").goal_utm == "-1.5e3,-2.5"
    with pytest.raises(SystemExit):  # --go is --goal or --goal-utm: still argparse's "ambiguous option"
        parsed("--go", "-33.8,151.2")


def test_only_pair_values_are_joined() -> None:
    argv = ["--goal", "--out", "o", "--k", "-1", "--", "--goal", "-1,2"]
    assert join_pair_values(argv, PAIR_OPTIONS) == argv  # a missing value, another option, after --
    with pytest.raises(SystemExit):  # argparse's own "expected one argument"
        parsed("--goal", "--k", "2")


@pytest.mark.parametrize("value", ["-33.8", "-33.8,abc", "-33.8,151.2,7", "-x", "-inf,3"])
def test_a_malformed_pair_is_one_input_error(value: str) -> None:
    text = parsed("--goal", value).goal
    with pytest.raises(InputError, match="--goal: ") as exc:
        parse_pair(text, "--goal")
    assert "\n" not in str(exc.value)


def test_malformed_negative_goal_is_a_one_line_error_of_the_cli(tiny_model, prepared_scenes, tmp_path, capsys) -> None:
    rc = onboard_cli(["--model", str(tiny_model), "--scene", str(prepared_scenes / "s00"), "--goal", "-33.8,abc",
                      "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and err == ["error: --goal: expected two comma-separated numbers, got '-33.8,abc'"]
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("epsg", [32719, 32756], ids=["south-west", "south-east"])
def test_onboard_plans_to_a_southern_goal(epsg: int, tiny_model, tmp_path, monkeypatch) -> None:
    import tests.helpers.scenes as scenes

    monkeypatch.setattr(scenes, "TEST_CRS", CRS.from_epsg(epsg))  # UTM 19S (Chile) / 56S (Australia)
    sc = scenes.make_prepared_scene(tmp_path / "scenes", "south", 0, size=64)
    grid = SceneGrid.from_dict(json.loads((sc / "meta.json").read_text())["grid"])

    def latlon(row: int, col: int) -> str:
        lon, lat = to_wgs84(grid.crs, *(np.atleast_1d(v) for v in grid.cell_to_world(row, col)))
        assert lat[0] < 0 and (lon[0] < 0) == (epsg == 32719)
        return f"{float(lat[0])!r},{float(lon[0])!r}"

    out = tmp_path / "out"
    assert onboard_cli(["--model", str(tiny_model), "--scene", str(sc), "--goal", latlon(8, 50),
                        "--start", latlon(50, 8), "--out", str(out), "--k", "1", "--no-png"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["goal_cell"] == [8, 50] and summary["start_cell"] == [50, 8] and summary["utm_epsg"] == epsg
