"""The onboard CLI end to end on a prepared scene, and every bad input -> error, exit 2, no outputs."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from lightning_trav_deploy.onboard import check_scene_matches, cli

from lightning_trav import InputError
from lightning_trav.data.scene import read_meta
from lightning_trav.geo.crs import from_wgs84, to_wgs84
from lightning_trav.geo.raster_io import read_geotiff, write_geotiff
from lightning_trav.runtime.constraints import Constraints
from lightning_trav.runtime.costmap_io import read_costmap
from tests.deploy.onnx_models import make_tiny_onnx

OUTPUTS = ("route.geojson", "route.gpx", "route.csv", "costmap.tif", "costmap_nav2.tif", "map.yaml", "map.pgm",
           "routes.png", "summary.json")


def scene_dir(prepared_scenes: Path) -> Path:
    return prepared_scenes / "s00"


def utm_of(scene: Path, row: int, col: int) -> str:
    x, y = read_meta(scene).scene_grid.cell_to_world(row, col)
    return f"{float(x)!r},{float(y)!r}"


def latlon_of(scene: Path, row: int, col: int) -> str:
    g = read_meta(scene).scene_grid
    x, y = g.cell_to_world(row, col)
    lon, lat = to_wgs84(g.crs, np.array([x]), np.array([y]))
    return f"{float(lat[0])!r},{float(lon[0])!r}"


def test_onboard_writes_every_output(tiny_model, prepared_scenes, tmp_path, capsys) -> None:
    sc = scene_dir(prepared_scenes)
    out = tmp_path / "out"
    rc = cli(["--model", str(tiny_model), "--scene", str(sc), "--goal", latlon_of(sc, 5, 58),
              "--start-utm", utm_of(sc, 58, 4), "--out", str(out), "--k", "3", "--spacing", "5", "--tile", "32"])
    assert rc == 0
    assert all((out / f).is_file() for f in OUTPUTS)
    printed = capsys.readouterr().out
    assert "length_m" in printed and "mean_cost" in printed and "cost_per_m" in printed
    summary = json.loads((out / "summary.json").read_text())
    assert summary["start_cell"] == [58, 4] and summary["goal_cell"] == [5, 58]
    assert summary["utm_epsg"] == 26910 and 1 <= len(summary["routes"]) <= 3
    rows = list(csv.DictReader((out / "route.csv").read_text().splitlines()))
    e = np.array([float(r["easting"]) for r in rows])
    n = np.array([float(r["northing"]) for r in rows])
    gaps = np.hypot(np.diff(e), np.diff(n))
    assert np.allclose(gaps[:-1], 5.0, atol=1e-6) and gaps[-1] <= 5.0 + 1e-6
    assert f"{float(e[0])!r},{float(n[0])!r}" == utm_of(sc, 58, 4)  # the route starts at the start cell centre
    gj = json.loads((out / "route.geojson").read_text())
    assert sum(f["properties"]["kind"] == "route" for f in gj["features"]) == len(summary["routes"])
    gpx = (out / "route.gpx").read_text()  # every alternative its own route, heights from height.tif
    assert gpx.count("<rte>") == len(summary["routes"]) and gpx.count("<ele>") > 0
    cost, grid = read_costmap(out / "costmap.tif")
    assert grid == read_meta(sc).scene_grid and cost.dtype == np.float32 and 0 <= cost.min() and cost.max() <= 1
    codes, _ = read_geotiff(out / "costmap_nav2.tif")
    valid, _ = read_geotiff(sc / "valid.tif")
    # default constraints: cells without LiDAR keep their predicted cost (--no-lidar unknown codes them 255)
    assert codes.dtype == np.uint8 and (valid == 0).any() and codes.max() <= 254
    assert summary["constraints"] == Constraints().to_dict() and summary["unknown_cells"] == 0


def test_a_scene_inside_the_trained_cell_size_range_is_accepted(prepared_scenes, tmp_path) -> None:
    from lightning_trav.data.scene import load_scene
    from lightning_trav.runtime.session import ModelSession

    scene = load_scene(scene_dir(prepared_scenes))
    assert scene.grid.res == 1.0
    wide = ModelSession(make_tiny_onnx(tmp_path / "wide.onnx", g_res=1.2, g_res_range=[0.9, 1.5]))
    check_scene_matches(scene, wide)  # 1 m lies in the trained 0.9-1.5 m
    with pytest.raises(InputError, match="outside the model's training G_res 1.200 m"):
        check_scene_matches(scene, ModelSession(make_tiny_onnx(tmp_path / "one.onnx", g_res=1.2)))


def test_default_start_is_scene_centre(tiny_model, prepared_scenes, tmp_path) -> None:
    sc = scene_dir(prepared_scenes)
    out = tmp_path / "o"
    assert cli(["--model", str(tiny_model), "--scene", str(sc), "--goal-utm", utm_of(sc, 10, 10),
                "--out", str(out), "--k", "1", "--no-png"]) == 0
    assert json.loads((out / "summary.json").read_text())["start_cell"] == [32, 32]


def _fails(argv: list[str], out: Path, capsys, match: str) -> None:
    assert cli(argv + ["--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]  # after any progress bar
    assert err.startswith("error: ") and match in err, err
    assert not out.exists() or not any(out.iterdir())


def test_bad_inputs(tiny_model, prepared_scenes, tmp_path, capsys) -> None:
    sc = scene_dir(prepared_scenes)
    goal = ["--goal-utm", utm_of(sc, 5, 58)]
    base = ["--scene", str(sc), *goal]
    out = tmp_path / "out"
    _fails(["--model", str(tmp_path / "none.onnx"), *base], out, capsys, "model file not found")
    corrupt = tmp_path / "corrupt.onnx"
    corrupt.write_bytes(b"\x08\x07garbage" * 50)
    _fails(["--model", str(corrupt), *base], out, capsys, "not a loadable ONNX model")
    _fails(["--model", str(make_tiny_onnx(tmp_path / "g2.onnx", g_res=2.0)), *base], out, capsys, "G_res")
    narrow = make_tiny_onnx(tmp_path / "g3.onnx", g_res=2.0, g_res_range=[1.5, 3.0])  # scene at 1 m: outside
    _fails(["--model", str(narrow), *base], out, capsys, "outside the model's training G_res 1.500-3.000 m")
    _fails(["--model", str(make_tiny_onnx(tmp_path / "ch.onnx", lidar_channels=["height"] * 8)), *base], out, capsys,
           "must begin with the default channels")
    _fails(["--model", str(tiny_model), "--scene", str(tmp_path), *goal], out, capsys, "not a prepared scene")
    _fails(
        ["--model", str(tiny_model), "--scene", str(sc), "--goal-utm", "1.0,2.0"], out, capsys, "outside the costmap"
    )
    _fails(["--model", str(tiny_model), "--scene", str(sc), "--goal", "44.2,abc"], out, capsys, "two comma-separated")


def test_lethal_pose_and_unreachable_goal(prepared_scenes, tmp_path, capsys) -> None:
    src = scene_dir(prepared_scenes)
    sc = tmp_path / "scene"
    sc.mkdir()
    for f in src.iterdir():
        (sc / f.name).write_bytes(f.read_bytes())
    water, grid = read_geotiff(sc / "osm_water.tif")
    water[:] = 0
    water[40:52, 40:52] = 1  # a lake ring around (46, 46): lethal with its 1-cell rim
    water[43:49, 43:49] = 0
    write_geotiff(sc / "osm_water.tif", water, grid)
    model = make_tiny_onnx(tmp_path / "lethal.onnx", lethal_water=True)
    out = tmp_path / "out"
    common = ["--model", str(model), "--scene", str(sc), "--snap-radius", "0.5"]
    _fails([*common, "--start-utm", utm_of(sc, 5, 5), "--goal-utm", utm_of(sc, 46, 46)], out, capsys, "unreachable")
    _fails([*common, "--start-utm", utm_of(sc, 40, 45), "--goal-utm", utm_of(sc, 5, 5)], out, capsys,
           "pose on lethal terrain")
    _fails([*common, "--start-utm", utm_of(sc, 5, 5), "--goal-utm", utm_of(sc, 40, 45)], out, capsys,
           "goal on lethal terrain")
    # a wide enough snap radius is the documented fallback: start moved off the lake rim
    assert cli(["--model", str(model), "--scene", str(sc), "--snap-radius", "3", "--start-utm", utm_of(sc, 40, 45),
                "--goal-utm", utm_of(sc, 5, 5), "--out", str(out), "--no-png", "--k", "1"]) == 0
    cost, _ = read_costmap(out / "costmap.tif")
    assert cost[46, 42] == 1.0  # the lake itself is lethal in the written costmap
    # Across the lake: every alternative goes around it (dense waypoints follow the grid route)
    across = tmp_path / "across"
    assert cli(["--model", str(model), "--scene", str(sc), "--start-utm", utm_of(sc, 46, 30), "--goal-utm",
                utm_of(sc, 46, 60), "--out", str(across), "--no-png", "--k", "3", "--spacing", "0.5"]) == 0
    cost, grid = read_costmap(across / "costmap.tif")
    lethal = cost >= 1.0
    assert lethal[40:52, 40:52].sum() > 100 and not lethal[:, :38].any()  # the pond with its rim, and only it
    gj = json.loads((across / "route.geojson").read_text())
    routes = [f for f in gj["features"] if f["properties"]["kind"] == "route"]
    assert routes
    for f in routes:
        lon, lat = np.array(f["geometry"]["coordinates"]).T
        x, y = from_wgs84(grid.crs, lon, lat)
        r, c = (np.asarray(v, dtype=int) for v in grid.world_to_cell(x, y))
        assert not lethal[r, c].any(), f["properties"]
        over = (c >= 40) & (c < 52)
        assert np.all((r[over] < 40) | (r[over] >= 52))  # passes north or south of the pond
        assert f["properties"]["length_m"] > 30.0 + 4.0  # a detour: longer than the 30 m straight line


NO_TORCH = r"""
import sys
sys.modules["torch"] = None          # any `import torch` now raises ImportError
sys.modules["lightning"] = None
sys.modules["pytorch_lightning"] = None
import lightning_trav.runtime.session, lightning_trav.runtime.costmap_io
import lightning_trav_deploy.replan, lightning_trav_deploy.onboard, lightning_trav_deploy.waypoints
rc = lightning_trav_deploy.onboard.cli(sys.argv[1:])
assert sys.modules["torch"] is None
sys.exit(rc)
"""


def test_deploy_runs_without_torch(tiny_model, prepared_scenes, tmp_path) -> None:
    sc = scene_dir(prepared_scenes)
    out = tmp_path / "out"
    root = Path(__file__).resolve().parents[2]
    proc = subprocess.run(
        [sys.executable, "-c", NO_TORCH, "--model", str(tiny_model), "--scene", str(sc),
         "--goal-utm", utm_of(sc, 8, 50), "--out", str(out), "--k", "2", "--no-png"],
        cwd=root, capture_output=True, text=True, timeout=120, check=False,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert (out / "route.csv").is_file() and (out / "costmap.tif").is_file()


def test_jsonl_mode_replans_without_the_network(tiny_model, prepared_scenes, tmp_path) -> None:
    sc = scene_dir(prepared_scenes)
    g = read_meta(sc).scene_grid
    ox, oy = g.cell_to_world(32, 32)
    msgs = [
        {"type": "pose", "x": float(ox) - 20, "y": float(oy)},
        {"type": "obstacle", "x": float(ox), "y": float(oy), "radius": 3},
        {"type": "obstacle", "x": float(ox) + 1e4, "y": float(oy), "radius": 3},
    ]
    root = Path(__file__).resolve().parents[2]
    proc = subprocess.run(
        [sys.executable, "-m", "lightning_trav_deploy.onboard",
                "--model", str(tiny_model), "--scene", str(sc), "--goal-utm",
         f"{float(ox) + 25},{float(oy)}", "--out", str(tmp_path / "o"), "--k", "1", "--no-png", "--jsonl"],
        cwd=root, input="\n".join(json.dumps(m) for m in msgs) + "\n", capture_output=True, text=True, timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    replies = [json.loads(line) for line in proc.stdout.splitlines()]  # stdout holds only JSON lines
    assert [r["type"] for r in replies] == ["route", "route", "error"]
    pts = np.array(replies[1]["routes"][0]["utm"])
    assert np.all(np.hypot(pts[:, 0] - float(ox), pts[:, 1] - float(oy)) > 3.0)
    assert "outside the costmap" in replies[2]["message"]


def test_default_mission_is_the_longest_trajectory(tiny_model, prepared_scenes, tmp_path) -> None:
    from lightning_trav.data.scene import load_scene

    sc = scene_dir(prepared_scenes)
    scene = load_scene(sc, with_rgb=False)
    longest = max(scene.trajectories, key=lambda t: t["length_m"])["xy"]
    want = [[int(v) for v in scene.grid.world_to_cell(*p)] for p in (longest[0], longest[-1])]
    out = tmp_path / "o"
    assert cli(["--model", str(tiny_model), "--scene", str(sc), "--out", str(out), "--k", "1", "--no-png"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert [summary["start_cell"], summary["goal_cell"]] == want


def _onboard_proc(tiny_model: Path, sc: Path, out: Path) -> subprocess.Popen:
    root = Path(__file__).resolve().parents[2]
    return subprocess.Popen([sys.executable, "-m", "lightning_trav_deploy.onboard", "--model", str(tiny_model),
                             "--scene", str(sc), "--goal-utm", utm_of(sc, 8, 50), "--out", str(out), "--k", "2"],
                            cwd=root, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _staging(out: Path) -> list[str]:
    return sorted(p.name for p in out.iterdir() if p.name.startswith(".staging")) if out.is_dir() else []


@pytest.mark.timeout(180)
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_a_killed_run_leaves_no_staging_folder(tiny_model, prepared_scenes, tmp_path, sig) -> None:
    # before: OUT/.staging-* stayed forever after SIGTERM or SIGKILL
    sc, out = scene_dir(prepared_scenes), tmp_path / "out"
    run = _onboard_proc(tiny_model, sc, out)
    end = time.monotonic() + 120
    while not _staging(out):  # stop it while it writes its outputs
        assert run.poll() is None, f"run ended before it was killed: {run.communicate()}"
        if time.monotonic() >= end:  # a bounded wait, not a timing target
            pytest.fail("the run never staged its outputs")
        time.sleep(0.001)
    os.kill(run.pid, signal.SIGSTOP)
    os.kill(run.pid, sig)
    os.kill(run.pid, signal.SIGCONT)
    _, err = run.communicate(timeout=60)
    assert run.returncode == (-sig if sig == signal.SIGKILL else 128 + sig), err
    assert "Traceback" not in err
    if sig == signal.SIGKILL:  # nothing runs in a killed process: the next run into OUT removes it
        assert _staging(out)
        again = _onboard_proc(tiny_model, sc, out)
        _, err = again.communicate(timeout=120)
        assert again.returncode == 0, err
    assert _staging(out) == []
