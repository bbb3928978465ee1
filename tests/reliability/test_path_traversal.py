"""Case 2: scene ids and index paths from a downloaded scenes folder cannot leave their roots."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from lightning_trav import InputError
from lightning_trav.data.scene import list_scenes, read_meta
from lightning_trav.data.training.splits import scene_entries
from lightning_trav.output_dirs import safe_join
from tests.helpers.scenes import make_prepared_scenes

pytestmark = pytest.mark.timeout(120)


BAD_IDS = ["../../evil", "/tmp/evil_abs", "..", "a/b", ".hidden", "index.json"]


def _with_scene_id(scene_dir: Path, sid: str) -> None:
    meta = json.loads((scene_dir / "meta.json").read_text())
    meta["scene_id"] = sid
    (scene_dir / "meta.json").write_text(json.dumps(meta))


@pytest.mark.parametrize("sid", BAD_IDS)
def test_meta_scene_id_must_be_one_component(tmp_path, sid):
    (d,) = make_prepared_scenes(tmp_path, n_scenes=1, size=32)
    _with_scene_id(d, sid)
    with pytest.raises(InputError, match=r"meta.json: scene id"):
        read_meta(d)


def test_benchmark_writes_nothing_outside_its_folder(tmp_path, capsys):
    from lightning_trav.benchmark.cli import cli

    scenes = tmp_path / "deep" / "er" / "scenes"
    dirs = make_prepared_scenes(scenes, n_scenes=2, size=32)
    _with_scene_id(dirs[1], "../../evil")
    out = tmp_path / "deep" / "er" / "res"
    rc = cli(["--scenes", str(scenes), "--split", "all", "--methods", "uniform", "--out", str(out), "--no-progress"])
    assert rc == 2
    assert "scene id '../../evil': must be a single file-name component" in capsys.readouterr().err
    assert not list(tmp_path.rglob("*evil*")) and not out.exists()  # before: routes/figures under deep/


def test_predict_maps_stay_inside_the_output_folder(tmp_path):
    from lightning_trav.predict_writer import write_scene_maps

    (d,) = make_prepared_scenes(tmp_path / "scenes", n_scenes=1, size=32)
    _with_scene_id(d, "/tmp/evil_abs")
    with pytest.raises(InputError, match="scene id '/tmp/evil_abs'"):
        write_scene_maps(tmp_path / "pred", d, np.zeros((32, 32), np.float32))
    assert not Path("/tmp/evil_abs").exists() and not (tmp_path / "pred").exists()
    with pytest.raises(InputError):
        safe_join(tmp_path, "../x")


@pytest.mark.parametrize("path", ["../elsewhere", "/etc", "s00/../../x", ""])
def test_index_paths_must_name_a_folder_in_the_root(tmp_path, path):
    make_prepared_scenes(tmp_path / "scenes", n_scenes=1, size=32)
    idx = tmp_path / "scenes" / "index.json"
    doc = json.loads(idx.read_text())
    doc["scenes"][0]["path"] = path
    idx.write_text(json.dumps(doc))
    for read in (list_scenes, scene_entries):
        with pytest.raises(InputError, match=r"index.json: entry 0 path"):
            read(tmp_path / "scenes")


def test_index_entry_without_path(tmp_path):
    make_prepared_scenes(tmp_path / "scenes", n_scenes=1, size=32)
    idx = tmp_path / "scenes" / "index.json"
    idx.write_text(json.dumps({"scenes": [{"id": "s00"}]}))
    with pytest.raises(InputError, match=r"index.json: entry 0 has no 'path'"):
        list_scenes(tmp_path / "scenes")
