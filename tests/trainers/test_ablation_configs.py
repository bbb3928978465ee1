"""The ablation configs A-D differ from each other only in the loss variant."""

from __future__ import annotations

import yaml

from tests.trainers.conftest import CONFIGS


def _load(name: str) -> dict:
    return yaml.safe_load((CONFIGS / f"{name}.yaml").read_text())


def _strip(doc: dict) -> dict:
    """The config without what is meant to differ: the loss variant and the run's names."""
    doc = yaml.safe_load(yaml.safe_dump(doc))
    doc["model"]["init_args"]["loss"].pop("variant")
    doc["trainer"].pop("default_root_dir")
    doc["trainer"]["logger"]["init_args"].pop("name")
    return doc


def test_ablations_a_to_d_share_everything_but_the_loss():
    docs = {v: _load(f"ablation_{v}") for v in "ABCD"}
    assert {v: d["model"]["init_args"]["loss"]["variant"] for v, d in docs.items()} == {
        v: v for v in "ABCD"
    }
    ref = _strip(docs["A"])
    for v in "BCD":
        assert _strip(docs[v]) == ref, v
    # the paper's two heads: without the coupling, A's T gets no gradient from the corridors
    assert ref["model"]["init_args"]["network"]["trav_coupling"] is False


def test_ablation_d_is_the_default_loss_and_data():
    d, default = _load("ablation_D"), _load("default")
    assert d["model"]["init_args"]["loss"] == default["model"]["init_args"]["loss"]
    assert d["data"] == default["data"]
    net_d = dict(d["model"]["init_args"]["network"])
    net_default = dict(default["model"]["init_args"]["network"])
    assert net_d.pop("trav_coupling") is False and net_default.pop("trav_coupling") is True
    assert net_d == net_default
