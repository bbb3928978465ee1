"""The ablation configs are overlays on default.yaml holding only what differs: run names, loss variant, heads."""

from __future__ import annotations

import yaml

from tests.trainers.conftest import CONFIGS, merged_config


def _load(name: str) -> dict:
    return yaml.safe_load((CONFIGS / f"{name}.yaml").read_text())


# What an overlay may hold besides its network and loss keys: the run's names.
RUN_NAMES = {"trainer": {"default_root_dir": None, "logger": {"init_args": {"name": None}}}}


def _keys(doc: dict) -> dict:
    return {k: _keys(v) if isinstance(v, dict) else None for k, v in doc.items()}


def test_overlays_hold_only_what_differs():
    for v in "ABCDE":
        doc = _load(f"ablation_{v}")
        args = doc.pop("model")["init_args"]
        assert _keys(doc) == RUN_NAMES, v
        assert doc["trainer"]["default_root_dir"] == f"runs/ablation_{v}"
        assert doc["trainer"]["logger"]["init_args"]["name"] == f"ablation_{v}"
        # A-D: the paper's two heads (without the coupling, A's T gets no gradient from the
        # corridors); E: one head, no goal conditioning
        net = {"single_head": True} if v == "E" else {"trav_coupling": False}
        assert args == {"network": net, "loss": {"variant": v}}, v


def test_overlay_merges_onto_default(capsys) -> None:
    base = merged_config(capsys, "default")
    cfg = merged_config(capsys, "default", "ablation_A")
    assert cfg["trainer"]["default_root_dir"] == "runs/ablation_A"
    assert cfg["trainer"]["logger"]["init_args"]["name"] == "ablation_A"
    assert cfg["trainer"]["logger"]["init_args"]["project"] == "lightning_trav"  # kept from default.yaml
    model, ref = cfg["model"]["init_args"], base["model"]["init_args"]
    # typed options merge key by key: only the overlay's keys change
    assert model["loss"] == {**ref["loss"], "variant": "A"}
    assert model["network"] == {**ref["network"], "trav_coupling": False}
    assert model["network"]["decoder"] == "unet" and model["network"]["image_scale"] == 2
    assert {k: v for k, v in model.items() if k not in ("network", "loss")} == {
        k: v for k, v in ref.items() if k not in ("network", "loss")}
    assert cfg["data"] == base["data"]
