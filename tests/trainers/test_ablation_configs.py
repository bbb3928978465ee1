"""The ablation configs are overlays on default.yaml holding only what differs: run names, loss variant, heads."""

from __future__ import annotations

import yaml

from tests.trainers.conftest import CONFIGS, run_main


def _load(name: str) -> dict:
    return yaml.safe_load((CONFIGS / f"{name}.yaml").read_text())


# What an overlay may hold besides the complete network and loss dicts (which a later --config
# replaces whole, so they are repeated in full and checked against default.yaml below).
RUN_NAMES = {"trainer": {"default_root_dir": None, "logger": {"init_args": {"name": None}}}}


def _keys(doc: dict) -> dict:
    return {k: _keys(v) if isinstance(v, dict) else None for k, v in doc.items()}


def test_overlays_hold_only_what_differs():
    default_net = dict(_load("default")["model"]["init_args"]["network"])
    default_loss = dict(_load("default")["model"]["init_args"]["loss"])
    assert default_loss.pop("variant") == "D"
    assert default_net.pop("trav_coupling") is True
    for v in "ABCDE":
        doc = _load(f"ablation_{v}")
        args = doc.pop("model")["init_args"]
        assert set(args) == {"network", "loss"}, v
        assert _keys(doc) == RUN_NAMES, v
        assert doc["trainer"]["default_root_dir"] == f"runs/ablation_{v}"
        assert doc["trainer"]["logger"]["init_args"]["name"] == f"ablation_{v}"
        loss, net = dict(args["loss"]), dict(args["network"])
        assert loss.pop("variant") == v and loss == default_loss, v
        # A-D: the paper's two heads (without the coupling, A's T gets no gradient from the
        # corridors); E: one head, no goal conditioning
        assert net.pop("trav_coupling" if v != "E" else "single_head") is (v == "E"), v
        assert net == default_net, v


def test_overlay_merges_onto_default(capsys) -> None:
    rc, out, err = run_main(capsys, [
        "fit", "--config", CONFIGS / "default.yaml", "--config", CONFIGS / "ablation_A.yaml", "--print_config",
    ])
    assert rc == 0, err
    cfg = yaml.safe_load(out)
    assert cfg["trainer"]["default_root_dir"] == "runs/ablation_A"
    assert cfg["trainer"]["logger"]["init_args"]["name"] == "ablation_A"
    assert cfg["trainer"]["logger"]["init_args"]["project"] == "lightning_trav"  # kept from default.yaml
    model = cfg["model"]["init_args"]
    assert model["loss"] == {"variant": "A", "warmup_epochs": 3}
    assert model["network"]["trav_coupling"] is False and model["network"]["image_encoder"] == "small_cnn"
    assert model["lr"] == _load("default")["model"]["init_args"]["lr"]
    assert cfg["data"]["init_args"]["scenes_root"] == "data/synth_default/scenes"
