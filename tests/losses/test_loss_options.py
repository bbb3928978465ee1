"""Typed loss options: presets, strict keys and values, plain-dict checkpoints (old ones too), the CLI."""

from __future__ import annotations

from dataclasses import fields

import pytest
import torch

from lightning_trav import InputError
from lightning_trav.losses import LossOptions, LossWeights, TravLoss, WeightOverrides, preset_weights
from tests.trainers.conftest import CONFIGS, run_main

NET = {"image_encoder": "small_cnn", "image_scale": 2, "fusion_stride": 4}


def test_presets_per_objective():
    assert preset_weights("D") == LossWeights() and LossWeights().irl == 0.0
    irl = preset_weights("B", "maxent_irl")
    assert (irl.path, irl.mass, irl.tv, irl.irl) == (0.0, 0.0, 0.0, 1.0)
    assert (irl.track, irl.traj, irl.intensity) == (0.2, 0.1, 0.0)  # B's anchors, no priors
    o = LossOptions(objective="maxent_irl", weights=WeightOverrides(tv=0.3, irl=2.0))
    assert o.resolved_weights.tv == 0.3 and o.resolved_weights.irl == 2.0 and o.resolved_weights.path == 0.0


def test_from_value_reads_old_partial_dicts_and_round_trips():
    old = {"variant": "b", "weights": {"tv": 0.5}, "warmup_epochs": 2}  # the dict form of older checkpoints
    o = LossOptions.from_value(old)
    assert (o.variant, o.objective, o.warmup_epochs, o.resolved_weights.tv) == ("B", "nnpu", 2, 0.5)
    assert o.resolved_weights.intensity == 0.0
    d = o.to_dict()

    def plain(x) -> bool:
        if isinstance(x, dict):
            return all(isinstance(k, str) and plain(v) for k, v in x.items())
        return x is None or isinstance(x, (bool, int, float, str))

    assert plain(d) and LossOptions.from_value(d) == o
    assert LossOptions.from_value(None) == LossOptions()
    assert LossOptions.from_value({"weights": None}) == LossOptions()


@pytest.mark.parametrize(
    "value,exc,match",
    [
        ({"varient": "D"}, TypeError, "unknown loss option"),
        ({"weights": {"smooth": 1.0}}, ValueError, "unknown loss weight"),
        ({"objective": "irl"}, ValueError, "objective must be one of"),
        ({"variant": "F"}, ValueError, "variant must be one of"),
        ({"irl_beta": 0.0}, ValueError, "irl_beta"),
        ({"prior": 1.5}, ValueError, "in \\(0, 1\\)"),
        (["D"], TypeError, "mapping"),
    ],
)
def test_wrong_keys_and_values_are_errors(value, exc, match):
    with pytest.raises(exc, match=match):
        LossOptions.from_value(value)


def test_travloss_keywords_override_options():
    loss = TravLoss(LossOptions(variant="C"), objective="maxent_irl", irl_beta=5.0)
    assert (loss.variant, loss.objective, loss.options.irl_beta) == ("C", "maxent_irl", 5.0)
    assert loss.weights == preset_weights("C", "maxent_irl")


def test_task_saves_a_plain_dict_and_loads_weights_only(tmp_path):
    from lightning_trav.module import TravTask

    task = TravTask(network=NET, loss=LossOptions(objective="maxent_irl", irl_beta=7.0, prior=0.1))
    assert isinstance(task.hparams["loss"], dict) and task.hparams["loss"]["objective"] == "maxent_irl"
    ckpt = tmp_path / "new.ckpt"
    torch.save({"state_dict": task.state_dict(), "hyper_parameters": dict(task.hparams),
                "pytorch-lightning_version": "2.6.0"}, ckpt)
    loaded = TravTask.load_from_checkpoint(ckpt, map_location="cpu", weights_only=True)
    assert loaded.loss.options == task.loss.options
    # a checkpoint of the older code: hparams['loss'] is the partial kwargs dict
    old = dict(task.hparams, loss={"variant": "A", "weights": {"tv": 0.5}})
    torch.save({"state_dict": task.state_dict(), "hyper_parameters": old, "pytorch-lightning_version": "2.6.0"},
               tmp_path / "old.ckpt")
    loaded = TravTask.load_from_checkpoint(tmp_path / "old.ckpt", map_location="cpu", weights_only=True)
    assert loaded.loss.variant == "A" and loaded.loss.weights.tv == 0.5 and loaded.loss.objective == "nnpu"
    with pytest.raises(InputError, match="model.loss"):
        TravTask(network=NET, loss={"variant": "D", "objectiv": "nnpu"})


def test_print_config_lists_every_loss_key_and_rejects_a_wrong_one(capsys):
    rc, out, _ = run_main(capsys, ["fit", "--config", CONFIGS / "default.yaml", "--config", CONFIGS / "irl.yaml",
                                   "--print_config"])
    assert rc == 0
    loss_block = out.split("    loss:\n", 1)[1]
    for f in fields(LossOptions):
        assert f"      {f.name}:" in loss_block, f.name
    for f in fields(WeightOverrides):
        assert f"        {f.name}:" in loss_block, f.name
    assert "      objective: maxent_irl\n" in loss_block
    rc, _, err = run_main(capsys, ["fit", "--config", CONFIGS / "default.yaml",
                                   "--model.init_args.loss.irl_corridor_radius", "wide", "--print_config"])
    assert rc == 2 and "irl_corridor_radius" in err
