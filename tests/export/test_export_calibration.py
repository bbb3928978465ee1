"""`lightning-trav calibrate` writes the calibration into the checkpoint; export carries it to deploy's ModelMeta."""

from __future__ import annotations

import shutil

import pytest
import torch
from lightning_trav_deploy.onboard import model_calibration
from lightning_trav_export.__main__ import cli as export

from lightning_trav.benchmark.calibrate_cli import cli as calibrate
from lightning_trav.benchmark.learned import LearnedCostmap
from lightning_trav.runtime.calibration import CHECKPOINT_KEY, IDENTITY, Calibration
from lightning_trav.runtime.session import ModelSession

GRID = ["--gammas", "1", "3", "--length-weights", "0.05", "0.2"]


def test_calibration_round_trips_ckpt_to_onnx_to_deploy(small_ckpt, prepared_scenes, tmp_path, capsys) -> None:
    ckpt = tmp_path / "m.ckpt"
    shutil.copy(small_ckpt, ckpt)
    before = torch.load(ckpt, weights_only=True)
    assert calibrate(["--ckpt", str(ckpt), "--scenes", str(prepared_scenes), "--split", "all", *GRID,
                      "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "chosen: C = " in printed and "| gamma" in printed
    after = torch.load(ckpt, weights_only=True)
    cal = Calibration.from_dict(after[CHECKPOINT_KEY])
    assert cal.tuned_on.startswith(str(prepared_scenes)) and cal.n_trajectories > 0
    assert (cal.gamma, cal.length_weight) in {(1.0, 0.05), (1.0, 0.2), (3.0, 0.05), (3.0, 0.2)}
    assert cal.mean_d_frechet_m <= cal.identity_d_frechet_m
    # nothing else in the checkpoint changed
    assert set(after) - set(before) == {CHECKPOINT_KEY}
    assert set(after["state_dict"]) == set(before["state_dict"])
    for k, v in before["state_dict"].items():  # class_prior may be NaN (unset): NaN equals NaN here
        torch.testing.assert_close(after["state_dict"][k], v, rtol=0, atol=0, equal_nan=True)
    assert after["hyper_parameters"] == before["hyper_parameters"]
    assert LearnedCostmap(ckpt).calibration == cal  # the benchmark's learned row reads it from the checkpoint
    onnx = tmp_path / "m.onnx"
    assert export(["--ckpt", str(ckpt), "--out", str(onnx), "--tile", "64", "--g-res", "1.0"]) == 0
    meta = ModelSession(onnx).meta
    assert Calibration.from_dict(meta.calibration) == cal
    assert model_calibration(ModelSession(onnx)) == (cal, "model metadata")
    assert LearnedCostmap(onnx).calibration == cal


def test_an_uncalibrated_checkpoint_exports_no_calibration(small_ckpt, small_onnx) -> None:
    assert CHECKPOINT_KEY not in torch.load(small_ckpt, weights_only=True)
    assert ModelSession(small_onnx).meta.calibration == {}
    assert LearnedCostmap(small_ckpt).calibration is IDENTITY


def test_dry_run_and_out_leave_the_checkpoint_as_it_was(small_ckpt, prepared_scenes, tmp_path) -> None:
    ckpt = tmp_path / "m.ckpt"
    shutil.copy(small_ckpt, ckpt)
    raw = ckpt.read_bytes()
    common = ["--ckpt", str(ckpt), "--scenes", str(prepared_scenes), "--split", "all", "--gammas", "1",
              "--length-weights", "0.05", "--no-progress"]
    assert calibrate([*common, "--dry-run"]) == 0 and ckpt.read_bytes() == raw
    out = tmp_path / "cal.ckpt"
    assert calibrate([*common, "--out", str(out)]) == 0 and ckpt.read_bytes() == raw
    assert Calibration.from_dict(torch.load(out, weights_only=True)[CHECKPOINT_KEY]).gamma == 1.0
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp file left


@pytest.mark.parametrize("case", ["onnx", "missing", "no_scenes", "bad_gamma", "empty_split"])
def test_bad_input_is_one_line(case, small_ckpt, small_onnx, prepared_scenes, tmp_path, capsys) -> None:
    ckpt = tmp_path / "m.ckpt"
    shutil.copy(small_ckpt, ckpt)
    args, want = {
        "onnx": (["--ckpt", str(small_onnx)], f"error: {small_onnx}: --ckpt must be a Lightning checkpoint (.ckpt)"),
        "missing": (["--ckpt", str(tmp_path / "no.ckpt")], f"error: {tmp_path / 'no.ckpt'}: model file not found"),
        "no_scenes": (["--ckpt", str(ckpt)],
                      f"error: {ckpt}: the checkpoint records no training scenes; pass --scenes"),
        "bad_gamma": (["--ckpt", str(ckpt), "--scenes", str(prepared_scenes), "--split", "all", "--gammas", "-1"],
                      "error: --gammas: -1.0 is not > 0"),
        "empty_split": (["--ckpt", str(ckpt), "--scenes", str(prepared_scenes), "--split", "nope"],
                        "error: split 'nope': expected one of"),
    }[case]
    raw = ckpt.read_bytes()
    assert calibrate([*args, "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(want), err
    assert ckpt.read_bytes() == raw
