"""The training-speed overlays (docs/training_speed.md) and fit's tip where bf16 pays."""

from __future__ import annotations

import pytest

from lightning_trav.cli import precision_hint
from tests.trainers.conftest import merged_config

# overlay -> (trainer keys, model keys besides network, network keys) it changes on top of default.yaml
SPEED = {
    "bf16": ({"precision": "bf16-mixed"}, {"channels_last": True}, {}),
    "fast_cl": ({}, {"channels_last": True}, {"lidar_full_width": 32, "decoder_width": 16}),
    "fast": ({}, {}, {"lidar_full_width": 32, "decoder_width": 16}),
}


@pytest.mark.parametrize("overlay", sorted(SPEED))
def test_speed_overlay_changes_only_its_keys(capsys, overlay: str) -> None:
    base, cfg = merged_config(capsys, "default"), merged_config(capsys, "default", overlay)
    trainer, model, net = SPEED[overlay]
    drop = {"default_root_dir", "callbacks", "logger"}  # the run folder names follow the last config
    assert {k: v for k, v in cfg["trainer"].items() if k not in drop} == {
        **{k: v for k, v in base["trainer"].items() if k not in drop}, **trainer}
    got, ref = cfg["model"]["init_args"], base["model"]["init_args"]
    assert got["network"] == {**ref["network"], **net}
    assert {k: v for k, v in got.items() if k != "network"} == {
        **{k: v for k, v in ref.items() if k != "network"}, **model}


@pytest.mark.parametrize(
    ("accelerator", "precision", "native", "tip"),
    [("cpu", None, True, True), ("cpu", "32-true", True, True), ("cpu", 32, True, True),
     ("cpu", "bf16-mixed", True, False), ("gpu", None, True, False), ("cpu", None, False, False)],
)
def test_fit_tips_bf16_only_where_the_cpu_computes_it(monkeypatch, accelerator, precision, native, tip) -> None:
    monkeypatch.setattr(precision_hint, "native_bf16_cpu", lambda: native)
    hint = precision_hint.bf16_hint(accelerator, precision)
    assert (hint is not None) is tip
    if tip:
        assert "configs/bf16.yaml" in hint and "\n" not in hint


def test_native_bf16_probe_answers_on_this_cpu() -> None:
    assert isinstance(precision_hint.native_bf16_cpu(), bool)  # torch's probes exist or are skipped, never raise
