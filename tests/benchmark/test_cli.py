"""``benchmark`` end to end on tiny prepared scenes: every output file, recomputable metrics, errors."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from lightning_trav.benchmark.cli import cli
from lightning_trav.benchmark.protocol import ROW_COLUMNS
from lightning_trav.benchmark.stats import SUMMARY_COLUMNS
from lightning_trav.data.scene import load_scene
from lightning_trav.data.training.splits import scene_split
from lightning_trav.geo.polyline import resample_by_arclength
from lightning_trav.geo.raster_io import write_geotiff
from lightning_trav.planning import frechet
from lightning_trav.runtime.constraints import Constraints


def _external(tmp_path, root) -> str:
    """An external 'tool' costmap per scene: normalised slope, as another tool might write."""
    for d in sorted(root.glob("s*")):
        sc = load_scene(d, with_rgb=False)
        s = np.nan_to_num(sc.rasters["slope"], nan=0.0)
        write_geotiff(tmp_path / "ext" / f"{sc.scene_id}_cost.tif", (s / (s.max() + 1e-6)).astype(np.float32),
                      sc.grid, nodata=np.nan)
    return f"tool={tmp_path}/ext/{{scene}}_cost.tif"


def _read_csv(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def test_benchmark_writes_every_output(tmp_path, prepared_scenes, capsys):
    out = tmp_path / "res"
    rc = cli(["--scenes", str(prepared_scenes), "--split", "test", "--out", str(out), "--no-progress",
              "--costmap", _external(tmp_path, prepared_scenes)])
    assert rc == 0
    assert "| geometric |" in capsys.readouterr().out
    test_ids = [p.name for p in scene_split(prepared_scenes, "test")]
    assert test_ids  # 4 scenes: one goes to test
    for name in ("table.md", "table.csv", "table.json", "rows.csv", "corridors.csv", "figures/d_frechet.png"):
        assert (out / name).is_file(), name
    for sid in test_ids:
        assert (out / "routes" / f"{sid}.geojson").is_file() and (out / "figures" / f"{sid}.png").stat().st_size > 1000
    doc = json.loads((out / "table.json").read_text())
    assert doc["scenes"] == test_ids
    # the priors row is always scored: it is what the loss's LiDAR priors give before any learning
    assert [m["method"] for m in doc["methods"]] == ["geometric", "height", "uniform", "priors", "tool"]
    assert doc["best_baseline"] in ("geometric", "height", "tool")
    assert set(doc["geometric_weights"]) == set(test_ids)
    w = doc["geometric_weights"][test_ids[0]]["weights"]
    assert sum(w.values()) == pytest.approx(1.0)
    summary = _read_csv(out / "table.csv")
    assert list(summary[0]) == list(SUMMARY_COLUMNS)
    rows = _read_csv(out / "rows.csv")
    assert list(rows[0]) == list(ROW_COLUMNS)
    n_traj = sum(len(load_scene(prepared_scenes / s, with_rgb=False).trajectories) for s in test_ids)
    assert len(rows) == 5 * n_traj
    assert all(r["status"] == "ok" for r in rows)
    # Anyone can recompute d_F from the GeoJSON: driven path vs the flagged candidate.
    sid = test_ids[0]
    lonlat = json.loads((out / "routes" / f"{sid}.geojson").read_text())  # RFC 7946 for GIS tools
    lon, lat = lonlat["features"][0]["geometry"]["coordinates"][0]
    assert "crs" not in lonlat and -124 < lon < -122 and 44 < lat < 45
    gj = json.loads((out / "routes" / f"{sid}_utm.geojson").read_text())
    assert gj["crs"]["properties"]["name"].endswith("26910") and len(gj["features"]) == len(lonlat["features"])
    driven = {f["properties"]["trajectory_id"]: np.array(f["geometry"]["coordinates"])
              for f in gj["features"] if f["properties"]["role"] == "driven"}
    chosen = [f for f in gj["features"] if f["properties"]["role"] == "candidate" and f["properties"]["chosen"]]
    assert len(chosen) == 5 * len(driven)  # one per method
    by_row = {(r["trajectory_id"], r["method"]): r for r in rows if r["scene"] == sid}
    for f in chosen:
        p = f["properties"]
        a = resample_by_arclength(np.array(f["geometry"]["coordinates"]), 1.0)
        b = resample_by_arclength(driven[p["trajectory_id"]], 1.0)
        row = by_row[(p["trajectory_id"], p["method"])]
        assert frechet(a, b) == pytest.approx(float(row["d_frechet_m"]), rel=1e-6, abs=1e-9)
        assert int(row["chosen_index"]) == p["candidate_index"]
    md = (out / "table.md").read_text()
    assert "| method |" in md and "±" in md
    # the hard constraints the planner's costs were built with are recorded with the table
    assert {k: v for k, v in doc["constraints"].items() if k != "applied_to"} == Constraints().to_dict()
    assert doc["run"]["constraints_base"] == "defaults" and "Hard constraints (every method but oracles)" in md


def test_learned_onnx_model(tmp_path, prepared_scenes):
    from tests.deploy.onnx_models import make_tiny_onnx

    model = make_tiny_onnx(tmp_path / "tiny.onnx", image_scale=2, tile=32)
    out = tmp_path / "res"
    rc = cli(["--scenes", str(prepared_scenes), "--split", "test", "--out", str(out), "--no-progress",
              "--no-figures", "--model", f"tiny={model}", "--methods", "learned", "uniform", "priors"])
    assert rc == 0
    rows = _read_csv(out / "rows.csv")
    assert {r["method"] for r in rows} == {"tiny", "uniform", "priors"}
    learned = [r for r in rows if r["method"] == "tiny"]
    assert learned and all(r["status"] == "ok" for r in learned)
    assert all(0 < float(r["driven_mean_cost"]) < 1 for r in learned)
    doc = json.loads((out / "table.json").read_text())
    kinds = {m["method"]: m["kind"] for m in doc["methods"]}
    assert kinds == {"tiny": "learned", "uniform": "sanity", "priors": "ablation"}
    # these tiny scenes have no dense/sparse corridor pair: no corridor table is written
    assert doc["corridors"]["summary"] == [] and not (out / "corridors.md").exists()


@pytest.mark.parametrize(
    "extra,message",
    [
        (["--costmap", "tool=/nonexistent/{scene}.tif"], "external costmap not found"),
        (["--costmap", "badspec"], "expected NAME=PATTERN"),
        (["--model", "/nonexistent/m.ckpt"], "model file not found"),
        (["--methods", "learned"], "needs --model"),
        (["--split", "nosuch"], "split 'nosuch'"),
        (["--k", "0"], "--k 0"),
    ],
)
def test_bad_input_exits_2_without_outputs(tmp_path, prepared_scenes, capsys, extra, message):
    out = tmp_path / "res"
    rc = cli(["--scenes", str(prepared_scenes), "--out", str(out), "--no-progress", "--methods", "uniform", *extra])
    assert rc == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err and len(err.strip().splitlines()) == 1
    assert not (out / "table.json").exists()


@pytest.mark.filterwarnings("ignore::rasterio.errors.NotGeoreferencedWarning")
def test_costmap_grid_that_cannot_be_placed(tmp_path, prepared_scenes, capsys):
    import rasterio

    for d in sorted(prepared_scenes.glob("s*")):
        with rasterio.open(tmp_path / f"{d.name}.tif", "w", driver="GTiff", width=10, height=10, count=1,
                           dtype="float32") as dst:
            dst.write(np.zeros((10, 10), np.float32), 1)
    rc = cli(["--scenes", str(prepared_scenes), "--out", str(tmp_path / "res"), "--no-progress", "--methods",
              "--costmap", f"bad={tmp_path}/{{scene}}.tif"])
    assert rc == 2
    assert "no CRS to reproject from" in capsys.readouterr().err


def test_unloadable_checkpoint_fails_before_any_work(tmp_path, prepared_scenes, capsys):
    pytest.importorskip("torch")
    bad = tmp_path / "junk.ckpt"
    bad.write_bytes(b"not a checkpoint")
    out = tmp_path / "res"
    rc = cli(["--scenes", str(prepared_scenes), "--out", str(out), "--no-progress", "--model", str(bad)])
    assert rc == 2 and "junk.ckpt" in capsys.readouterr().err
    assert not out.exists()
