"""NetworkOptions: every build_network key typed and validated, hparams kept a plain dict."""

from __future__ import annotations

import dataclasses
import inspect

import pytest

from lightning_trav import InputError
from lightning_trav.models.network import TravNet
from lightning_trav.models.options import DECODERS, NetworkOptions


def test_defaults_round_trip_through_a_plain_dict():
    kw = NetworkOptions().as_kwargs()
    assert type(kw) is dict and kw["decoder"] == "unet" and set(DECODERS) == {"bilinear", "unet"}
    assert all(v is None or isinstance(v, (str, int, bool, dict, list)) for v in kw.values())  # weights_only-safe
    assert all(isinstance(c, str) for c in kw["lidar_channels"])
    assert NetworkOptions.from_dict(kw) == NetworkOptions()
    assert NetworkOptions.from_dict(None) == NetworkOptions()


def test_every_travnet_option_has_a_field():
    # TravNet's own arguments that come from the config (the encoder and lidar width are derived).
    net_args = set(inspect.signature(TravNet.__init__).parameters) - {"self", "image_encoder", "lidar_width",
                                                                       "fixed_tile"}
    assert net_args <= {f.name for f in dataclasses.fields(NetworkOptions)}


@pytest.mark.parametrize("bad,match", [
    ({"fusion_strid": 2}, "model.network: unknown key 'fusion_strid'"),
    ({"decoder": "unte"}, r"model.network.decoder: 'unte' is not one of \['bilinear', 'unet'\]"),
    ({"trav_coupling": "false"}, "model.network.trav_coupling: 'false' is not true or false"),
    ({"fusion_stride": 0}, "model.network.fusion_stride: 0 is not a positive integer"),
    ({"image_scale": True}, "model.network.image_scale: True is not a positive integer"),
    ({"tile": -1}, "model.network.tile: -1 is not a positive integer or null"),
    ({"n_refine": -1}, "model.network.n_refine: -1 is not an integer >= 0"),
    ({"encoder_kwargs": [1]}, "model.network.encoder_kwargs: \\[1\\] is not a mapping or null"),
])
def test_bad_key_or_value_is_an_input_error_naming_it(bad, match):
    with pytest.raises(InputError, match=match):
        NetworkOptions.from_dict(bad)


def test_task_saves_the_plain_dict():
    pytest.importorskip("lightning")
    from lightning_trav.module import TravTask

    task = TravTask(network=NetworkOptions(decoder="bilinear", image_scale=2), loss={"prior": 0.1})
    assert task.hparams["network"] == NetworkOptions(decoder="bilinear", image_scale=2).as_kwargs()
    assert type(task.hparams["network"]) is dict and task.net.decoder_name == "bilinear"
    with pytest.raises(InputError, match="unknown key 'decodr'"):
        TravTask(network={"decodr": "unet"}, loss={"prior": 0.1})
