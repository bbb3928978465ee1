"""Case 10: a benchmark results folder is written as a whole; a failed run leaves the last one as it was."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from lightning_trav.benchmark.cli import cli
from lightning_trav.data.scene import read_meta
from lightning_trav.geo.raster_io import write_geotiff
from tests.helpers.scenes import make_prepared_scenes

pytestmark = pytest.mark.timeout(120)


def _tree(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def _args(scenes: Path, out: Path, *extra: str) -> list[str]:
    return ["--scenes", str(scenes), "--split", "all", "--methods", "uniform", "--out", str(out), "--no-progress",
            "--no-figures", *extra]


def test_failed_run_leaves_the_previous_results_untouched(tmp_path, capsys):
    scenes, out = tmp_path / "scenes", tmp_path / "res"
    dirs = make_prepared_scenes(scenes, n_scenes=2, size=32)
    assert cli(_args(scenes, out)) == 0
    before = _tree(out)
    assert "table.json" in before and "routes/s00.geojson" in before
    # an external costmap exists for the first scene only: the run fails after scoring it
    grid = read_meta(dirs[0]).scene_grid
    write_geotiff(tmp_path / "ext_s00.tif", np.full(grid.shape, 0.2, np.float32), grid, nodata=np.nan)
    capsys.readouterr()
    assert cli(_args(scenes, out, "--costmap", f"ext={tmp_path}/ext_{{scene}}.tif")) == 2
    assert "ext_s01.tif" in capsys.readouterr().err
    assert _tree(out) == before  # before the fix: new routes/s00.geojson beside the old table.json
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ext_s00.tif", "res", "scenes"]  # no lock file left


def test_first_failed_run_leaves_no_folder(tmp_path, capsys):
    scenes, out = tmp_path / "scenes", tmp_path / "res"
    make_prepared_scenes(scenes, n_scenes=2, size=32)
    assert cli(_args(scenes, out, "--costmap", f"ext={tmp_path}/nothing_{{scene}}.tif")) == 2
    assert not out.exists()


def test_a_folder_that_is_not_a_result_is_never_replaced(tmp_path, capsys):
    scenes, out = tmp_path / "scenes", tmp_path / "mine"
    make_prepared_scenes(scenes, n_scenes=1, size=32)
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    assert cli(_args(scenes, out)) == 2
    assert "not empty and not a previous result (no table.json; holds notes.txt)" in capsys.readouterr().err
    assert (out / "notes.txt").read_text() == "keep me"


@pytest.mark.parametrize("flag", ["--k", "--snap-radius"])
def test_bad_numbers_are_one_line(tmp_path, capsys, flag):
    scenes = tmp_path / "scenes"
    make_prepared_scenes(scenes, n_scenes=1, size=32)
    assert cli(_args(scenes, tmp_path / "res", flag, "0" if flag == "--k" else "-1")) == 2
    assert capsys.readouterr().err.startswith(f"error: {flag} ")
