"""Case 9: user-caused failures of fit, export and onboard are one `error:` line and exit 2; a bug is not."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from lightning_trav import InputError
from lightning_trav.cli_errors import run_cli, user_error
from lightning_trav.main import check_ckpt_path
from tests.helpers.scenes import make_prepared_scenes

pytestmark = pytest.mark.timeout(300)


class Pickled:
    """A class a weights-only load refuses."""


@pytest.fixture()
def scenes(tmp_path: Path) -> Path:
    make_prepared_scenes(tmp_path / "scenes", n_scenes=3, size=64)
    return tmp_path / "scenes"


def _fit(capsys, tmp_path: Path, scenes: Path, *extra) -> tuple[int, str]:
    from tests.trainers.conftest import CONFIGS, SMALL, overlay, run_main

    rc, _, err = run_main(capsys, ["fit", "--config", CONFIGS / "default.yaml", "--config", overlay(tmp_path / "run"),
                                   *SMALL, "--data.init_args.scenes_root", scenes, "--trainer.fast_dev_run", "1",
                                   *extra])
    return rc, err


def _error_line(err: str) -> str:
    lines = [x for x in err.strip().splitlines() if x.startswith("error: ")]
    # (a "--- Logging error ---" from a log handler left on an earlier test's closed capture is not ours)
    assert len(lines) == 1 and "lightning_trav.InputError" not in err and "raise InputError" not in err, err
    return lines[0]


def test_fit_with_an_index_entry_without_path(tmp_path, scenes, capsys):
    doc = json.loads((scenes / "index.json").read_text())
    del doc["scenes"][1]["path"]
    (scenes / "index.json").write_text(json.dumps(doc))
    rc, err = _fit(capsys, tmp_path, scenes)
    want = f"error: {scenes / 'index.json'}: entry 1 has no 'path' (rerun `prepare` to rewrite the index)"
    assert rc == 2 and _error_line(err) == want


def test_fit_with_a_truncated_geotiff_or_trajectories(tmp_path, scenes, capsys):
    tif = scenes / "s00" / "height.tif"
    tif.write_bytes(tif.read_bytes()[: tif.stat().st_size // 2])
    rc, err = _fit(capsys, tmp_path, scenes)
    assert rc == 2 and _error_line(err).startswith(f"error: {tif}: unreadable GeoTIFF, truncated or corrupt")
    make_prepared_scenes(scenes, n_scenes=3, size=64)  # whole again
    traj = scenes / "s00" / "trajectories.geojson"
    traj.write_text(traj.read_text()[:100])
    rc, err = _fit(capsys, tmp_path, scenes)
    assert rc == 2 and _error_line(err).startswith(f"error: {traj}: malformed trajectories GeoJSON")


def test_fit_with_a_bad_ckpt_path(tmp_path, scenes, capsys):
    import torch

    pickled = tmp_path / "pickled.ckpt"
    torch.save({"state_dict": {}, "obj": Pickled()}, pickled)
    rc, err = _fit(capsys, tmp_path, scenes, "--ckpt_path", pickled)
    assert rc == 2
    want = f"error: {pickled}: checkpoint holds pickled objects that weights_only loading refuses"
    assert _error_line(err).startswith(want)


class RunsCode:
    """Unpickling it runs a shell command (what a hostile checkpoint does)."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        import os

        return os.system, (f"touch {self.marker}",)


@pytest.mark.parametrize("form", ["torch.save", "bare pickle"])
def test_a_checkpoint_that_would_run_code_is_refused_as_such(tmp_path, capsys, form):
    # before (bare pickle): "cannot read checkpoint (not a torch file or truncated)"
    import pickle

    import torch
    from lightning_trav_export.__main__ import cli

    marker, ckpt, out = tmp_path / "ran", tmp_path / "hostile.ckpt", tmp_path / "m.onnx"
    payload = {"state_dict": {}, "x": RunsCode(marker)}
    if form == "torch.save":
        torch.save(payload, ckpt)
    else:
        ckpt.write_bytes(pickle.dumps(payload, protocol=4))
    assert cli(["--ckpt", str(ckpt), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"error: {ckpt}: checkpoint holds pickled objects that weights_only loading refuses "
                   f"(posix.system); load it with trusted=True only if you trust its origin"], err
    assert not marker.exists() and not out.exists()


def test_ckpt_path_checks(tmp_path):
    import torch

    good = tmp_path / "good.ckpt"
    torch.save({"state_dict": {"w": torch.zeros(2)}}, good)
    check_ckpt_path(good)
    check_ckpt_path("last")  # Lightning resolves these itself
    check_ckpt_path(None)
    with pytest.raises(InputError, match="checkpoint not found"):
        check_ckpt_path(tmp_path / "missing.ckpt")
    trunc = tmp_path / "trunc.ckpt"
    trunc.write_bytes(good.read_bytes()[:200])
    with pytest.raises(InputError, match=r"trunc.ckpt: cannot read checkpoint"):
        check_ckpt_path(trunc)
    with pytest.raises(InputError, match="names a folder"):
        check_ckpt_path(tmp_path)


def test_export_out_naming_a_folder(tmp_path, capsys):
    from lightning_trav_export.__main__ import cli

    assert cli(["--ckpt", str(tmp_path / "x.ckpt"), "--out", str(tmp_path / "dir.onnx")]) == 2  # missing ckpt
    assert "checkpoint not found" in _error_line(capsys.readouterr().err)
    (tmp_path / "dir.onnx").mkdir()
    assert cli(["--ckpt", str(tmp_path / "x.ckpt"), "--out", str(tmp_path / "dir.onnx")]) == 2
    want = f"error: {tmp_path / 'dir.onnx'}: --out names a folder; give the .onnx file to write"
    assert _error_line(capsys.readouterr().err) == want


def test_onboard_out_naming_a_file(tmp_path, capsys):
    from lightning_trav_deploy.onboard import cli

    f = tmp_path / "out.txt"
    f.write_text("x")
    assert cli(["--model", str(tmp_path / "m.onnx"), "--scene", str(tmp_path), "--out", str(f)]) == 2
    assert _error_line(capsys.readouterr().err) == f"error: {f}: --out exists and is not a folder"


def test_user_errors_and_bugs():
    assert user_error(PermissionError(13, "Permission denied", "/ro/x.tif")) == "/ro/x.tif: Permission denied"
    assert (user_error(OSError(28, "No space left on device", "/full/y.tif"))
            == "/full/y.tif: No space left on device (the disk is full)")
    wrapped = ValueError("jsonargparse wrapper")
    wrapped.__cause__ = InputError("a.tif: bad")
    assert user_error(wrapped) == "a.tif: bad"
    assert user_error(ZeroDivisionError("x")) is None and user_error(KeyError("k")) is None
    assert run_cli(lambda: (_ for _ in ()).throw(InputError("f: p"))) == 2
    with pytest.raises(ZeroDivisionError):  # a bug: Python prints the traceback, exit 1
        run_cli(lambda: 1 / 0)
