"""Agreement of costmaps with a known true cost: by hand, and through the benchmark CLI."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.stats import spearmanr

from lightning_trav.benchmark.agreement import (
    agreement,
    agreement_markdown,
    agreement_rows,
    agreement_summary,
)
from lightning_trav.benchmark.cli import cli
from lightning_trav.data.scene import load_scene
from lightning_trav.data.training.splits import scene_split
from lightning_trav.geo.raster_io import write_geotiff


def test_agreement_by_hand():
    truth = np.array([[0.1, 0.2], [0.4, 1.0]])
    cost = np.array([[0.2, 0.1], [0.7, 0.3]])
    a = agreement(cost, truth)
    # passable cells: (0.2 vs 0.1), (0.1 vs 0.2), (0.7 vs 0.4); the lethal cell scores apart
    assert a["n_cells"] == 3
    assert a["mae"] == pytest.approx((0.1 + 0.1 + 0.3) / 3)
    assert a["spearman"] == pytest.approx(spearmanr([0.2, 0.1, 0.7], [0.1, 0.2, 0.4]).statistic)
    assert a["spearman"] == pytest.approx(0.5)  # ranks (2,1,3) vs (1,2,3)
    assert a["cost_on_lethal"] == pytest.approx(0.3)
    assert agreement(truth, truth)["mae"] == 0.0 and agreement(truth, truth)["spearman"] == pytest.approx(1.0)
    # NaN cells are ignored; a constant costmap has no rank correlation
    cost[0, 0] = np.nan
    assert agreement(cost, truth)["n_cells"] == 2
    flat = agreement(np.full((2, 2), 0.5), truth)
    assert math.isnan(flat["spearman"]) and flat["mae"] == pytest.approx((0.4 + 0.3 + 0.1) / 3)


def test_rows_skip_the_oracle_and_summary_averages_scenes():
    t = np.array([[0.1, 0.5, 0.9]])
    rows = agreement_rows("s1", {"truth": t, "good": t * 0.5, "bad": 1 - t}, ["truth"])
    assert [r["method"] for r in rows] == ["good", "bad"]
    rows += agreement_rows("s2", {"truth": t, "good": t, "bad": 1 - t}, ["truth"])
    s = {r["method"]: r for r in agreement_summary(rows)}
    assert s["good"]["n_scenes"] == 2 and s["good"]["spearman"] == pytest.approx(1.0)
    assert s["good"]["mae"] == pytest.approx((np.abs(t * 0.5 - t).mean() + 0.0) / 2)
    assert s["bad"]["spearman"] == pytest.approx(-1.0)
    assert "| good | truth | 2 |" in agreement_markdown(list(s.values()))
    assert agreement_markdown([]) == ""


def test_benchmark_scores_methods_against_the_oracle(tmp_path, prepared_scenes, capsys):
    """A known cost per scene as --oracle-costmap: the CLI prints and writes the agreement."""
    test_ids = [p.name for p in scene_split(prepared_scenes, "test")]
    for sid in test_ids:
        sc = load_scene(prepared_scenes / sid, with_rgb=False)
        slope = np.nan_to_num(sc.rasters["slope"], nan=0.0)
        write_geotiff(tmp_path / f"{sid}_cost.tif", np.clip(slope / (slope.max() + 1e-6), 0, 0.99).astype(np.float32),
                      sc.grid, nodata=np.nan)
    out = tmp_path / "res"
    rc = cli(["--scenes", str(prepared_scenes), "--split", "test", "--out", str(out), "--no-progress",
              "--no-figures", "--methods", "height", "uniform",
              "--oracle-costmap", f"truth={tmp_path}/{{scene}}_cost.tif", "--no-constraints"])
    # (--no-constraints: uniform stays constant, no evidence-lethal cells)
    assert rc == 0
    printed = capsys.readouterr().out
    assert "Agreement with the true cost" in printed and "| height | truth |" in printed
    doc = json.loads((out / "table.json").read_text())
    by = {r["method"]: r for r in doc["oracle_agreement"]}
    assert set(by) == {"height", "uniform"}  # the oracle is not scored against itself
    assert by["uniform"]["spearman"] is None  # a constant map has no rank correlation (NaN -> null)
    assert doc["constraints"]["water"] is False and doc["constraints"]["max_slope_deg"] is None
    assert by["height"]["n_scenes"] == len(test_ids) and 0.0 <= by["height"]["mae"] <= 1.0
    assert (out / "oracle_agreement.csv").read_text().startswith("scene,method,oracle,n_cells,mae,spearman")
