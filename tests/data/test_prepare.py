"""`prepare`: raw layout -> scenes; optional modalities, reruns, atomicity, bad input, Autzen, synth."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from affine import Affine

from lightning_trav.data.prepare.cli import cli
from lightning_trav.data.prepare.sources import find_scenes
from lightning_trav.data.scene import list_scenes, load_scene
from tests.helpers.raw_data import UTM10, scene_origin, write_las, write_raw_scene, write_tif

SIZE = 240.0
SPACING_M = 1200.0  # between scene origins, a multiple of the 2 m G_res


def write_scene(raw: Path, sid: str, k: int, osm: bool = True, traces: str | None = "drive", seed: int = 0) -> None:
    """A 240 m square scene: LAZ (5 pts/m2, a 10 deg ramp), 0.5 m GeoTIFF, OSM GPKG, a KML trace off the track."""
    write_raw_scene(raw, sid, k, SIZE, spacing_m=SPACING_M, slope=np.tan(np.radians(10.0)), osm=osm,
                    traces=traces is not None, speed=8.0 if traces == "drive" else 1.2,  # m/s: vehicle or walking
                    trace_m=SIZE + 40, wiggle_m=20.0, seed=seed)


@pytest.fixture()
def raw(tmp_path: Path) -> Path:
    r = tmp_path / "raw"
    write_scene(r, "s1", 0)
    write_scene(r, "s2", 1, osm=False, traces=None)
    return r


def test_prepare_scene_contents(raw, tmp_path, capsys):
    out = tmp_path / "scenes"
    assert cli(["--raw", str(raw), "--out", str(out), "--no-progress"]) == 0
    text = capsys.readouterr()
    assert "note: s2: skipped, no osm, traces" in text.err
    assert "prepared 1 scenes" in text.out and "km2" in text.out and "km of kept driving" in text.out
    assert [p.name for p in list_scenes(out)] == ["s1"]
    sc = load_scene(out / "s1")
    m = sc.meta
    # 5 pts/m2 -> sqrt(3) = 1.73 m -> 4 imagery pixels of 0.5 m = 2.0 m
    assert m.g_res == pytest.approx(2.0) and m.img_factor == 4 and m.img_res == pytest.approx(0.5)
    assert m.point_density == pytest.approx(5.0, rel=0.05)
    assert sc.grid.crs.to_epsg() == 26910 and sc.grid.shape == (120, 120)
    valid = sc.rasters["valid"].astype(bool)
    assert valid.mean() > 0.95
    assert np.nanmax(np.abs(np.degrees(sc.rasters["slope"][valid]) - 10.0)) < 1.0
    assert np.isnan(sc.rasters["height"][~valid]).all()
    assert m.height_offset == pytest.approx(np.median(sc.rasters["height"][valid]))
    assert sc.rasters["osm_track"].sum() > 0 and sc.rasters["osm_road"].sum() == 0
    assert m.labeled and m.n_trajectories >= 1 and len(sc.trajectories) == m.n_trajectories
    assert sc.rasters["traj_count"].max() >= 1
    assert 0.24 < m.km_driven < 0.35  # the wiggly trace crosses the 240 m scene
    assert m.share_outside_osm is not None and 0.2 < m.share_outside_osm < 1.0
    assert m.traces_kept and m.traces_kept[0]["file"] == "s1.kml"
    # imagery: the raw pixels, cropped onto the grid (aligned, so bit-exact)
    assert sc.rgb.shape == (3, 480, 480)
    from lightning_trav.geo.raster_io import read_geotiff

    src, _ = read_geotiff(raw / "geotiff" / "s1.tif")
    np.testing.assert_array_equal(sc.rgb, src[:, 20:500, 20:500])
    idx = json.loads((out / "index.json").read_text())["scenes"]
    assert idx[0]["id"] == "s1" and idx[0]["labeled"] is True


def test_optional_modalities_and_rerun(raw, tmp_path, capsys):
    out = tmp_path / "scenes"
    assert cli(["--raw", str(raw), "--out", str(out), "--require", "lidar,imagery", "--no-progress"]) == 0
    s2 = load_scene(out / "s2")
    assert not s2.meta.labeled and s2.meta.extra["missing"] == ["osm", "traces"]
    assert all(s2.rasters[k].sum() == 0 for k in ("osm_road", "osm_track", "osm_path", "osm_water"))
    assert s2.trajectories == [] and s2.meta.share_outside_osm is None
    stamp = (out / "s1" / "meta.json").stat().st_mtime_ns
    capsys.readouterr()
    # an interrupted run's leftovers: a hidden partial folder, and a scene folder without meta.json
    (out / ".s2.partial-99999").mkdir()
    (out / "s2" / "meta.json").unlink()
    assert cli(["--raw", str(raw), "--out", str(out), "--require", "lidar,imagery", "--no-progress"]) == 0
    assert "2 scenes (1 already done" in capsys.readouterr().out
    assert (out / "s1" / "meta.json").stat().st_mtime_ns == stamp
    assert (out / "s2" / "meta.json").exists() and not (out / ".s2.partial-99999").exists()
    assert [p.name for p in list_scenes(out)] == ["s1", "s2"]


def test_parallel_workers(raw, tmp_path):
    out = tmp_path / "scenes"
    assert cli(["--raw", str(raw), "--out", str(out), "--require", "lidar", "--workers", "2", "--no-progress"]) == 0
    assert [p.name for p in list_scenes(out)] == ["s1", "s2"]


def test_all_traces_filtered_is_unlabeled(tmp_path, capsys):
    raw = tmp_path / "raw"
    write_scene(raw, "walk", 0, traces="walk")
    out = tmp_path / "scenes"
    assert cli(["--raw", str(raw), "--out", str(out), "--no-progress"]) == 0
    assert "warning: walk: all 1 traces were filtered out; scene marked unlabeled" in capsys.readouterr().err
    m = load_scene(out / "walk").meta
    assert not m.labeled and m.traces_dropped and m.traces_dropped[0]["reason"]
    assert json.loads((out / "index.json").read_text())["scenes"][0]["labeled"] is False


def _assert_failed(raw: Path, out: Path, capsys, pattern: str, *extra: str) -> None:
    rc = cli(["--raw", str(raw), "--out", str(out), "--require", "lidar,imagery", "--no-progress", *extra])
    err = capsys.readouterr().err
    assert rc == 2
    lines = [ln for ln in err.splitlines() if ln.startswith("error: ")]
    assert len(lines) == 1 and pattern in lines[0], err
    assert not (out / "bad").exists(), "partial scene left behind"
    assert not list(out.glob(".*partial*"))


def test_bad_inputs_fail_cleanly(tmp_path, capsys):
    raw = tmp_path / "raw"
    write_scene(raw, "bad", 0, osm=False, traces=None)
    laz = raw / "pointcloud" / "bad.laz"
    good = laz.read_bytes()
    out = tmp_path / "scenes"
    laz.write_bytes(good[: len(good) // 2])
    _assert_failed(raw, out, capsys, f"error: {laz}: ")
    laz.write_bytes(b"")
    _assert_failed(raw, out, capsys, f"error: {laz}: empty file")
    # no CRS in the header: an error unless --lidar-crs names it
    rng = np.random.default_rng(0)
    x0, y0 = scene_origin(0, SPACING_M)
    n = 50_000
    write_las(laz, x0 + rng.uniform(0, SIZE, n), y0 + rng.uniform(0, SIZE, n), np.full(n, 5.0), crs=None)
    _assert_failed(raw, out, capsys, "no CRS in the LAS header")
    _assert_failed(raw, out, capsys, "cannot parse CRS", "--lidar-crs", "EPSG:123456789")
    assert cli(["--raw", str(raw), "--out", str(out), "--require", "lidar,imagery", "--no-progress",
                "--lidar-crs", "EPSG:26910"]) == 0
    # imagery elsewhere: does not cover the LiDAR
    import shutil

    shutil.rmtree(out)
    tif = raw / "geotiff" / "bad.tif"
    write_tif(tif, np.zeros((3, 50, 50), np.uint8), UTM10, Affine(0.5, 0, x0 + 5000, 0, -0.5, y0))
    _assert_failed(raw, out, capsys, f"{tif}: imagery does not cover the LiDAR extent", "--lidar-crs", "EPSG:26910")
    # no scene at all
    rc = cli(["--raw", str(tmp_path / "nothing"), "--out", str(out), "--no-progress"])
    assert rc == 2 and "raw data folder not found" in capsys.readouterr().err


@pytest.mark.parametrize("n", [1, 14])
def test_too_few_points_are_blamed_on_the_point_cloud(tmp_path, capsys, n):
    # before (1 point at the scene's corner): "imagery does not cover the LiDAR extent (covers 0.0 % ...)"
    raw = tmp_path / "raw"
    write_scene(raw, "bad", 0, osm=False, traces=None)
    x0, y0 = scene_origin(0, SPACING_M)
    laz = raw / "pointcloud" / "bad.laz"
    write_las(laz, x0 + np.linspace(0, 1, n), y0 + np.linspace(0, 1, n), np.full(n, 100.0))
    _assert_failed(raw, tmp_path / "scenes", capsys, f"error: {laz}: the point cloud has too few points ({n} after "
                   f"dropping noise; a scene needs at least 15, the points of one cell: --min-points)")


def test_trace_prefix_matching(tmp_path):
    raw = tmp_path / "raw"
    for sid in ("a1", "a10"):
        (raw / "pointcloud").mkdir(parents=True, exist_ok=True)
        (raw / "pointcloud" / f"{sid}.laz").write_bytes(b"x")
    (raw / "trajectories").mkdir()
    for name in ("a1.kml", "a10.kml", "a10_extra.gpx", "a1_extra.gpx", "zz.gpx"):
        (raw / "trajectories" / name).write_text("")
    scenes, _ = find_scenes(raw, ("lidar",))
    assert sorted(p.name for p in scenes["a1"]["traces"]) == ["a1.kml", "a1_extra.gpx"]
    assert sorted(p.name for p in scenes["a10"]["traces"]) == ["a10.kml", "a10_extra.gpx"]


@pytest.mark.real
def test_autzen_real(real_data, tmp_path, capsys):
    from tests.helpers.scenes import autzen_raw_layout

    raw = autzen_raw_layout(real_data, tmp_path / "raw")
    out = tmp_path / "scenes"
    assert cli(["--raw", str(raw), "--out", str(out), "--require", "lidar,imagery", "--no-progress"]) == 0
    sc = load_scene(out / "autzen")
    m = sc.meta
    assert sc.grid.crs.to_epsg() == 26910  # NAD83 / UTM 10N from Lambert feet
    assert m.img_factor * m.img_res == pytest.approx(m.g_res) and m.img_res == pytest.approx(0.3048)
    assert 1.5 < m.point_density < 5.0
    count_ok = m.point_density * m.g_res**2 >= 15
    assert count_ok and m.g_res <= 4.0
    h = sc.rasters["height"][sc.rasters["valid"].astype(bool)]
    assert 115 < np.median(h) < 145  # metres above the datum (the file holds 406-520 ft)
    # the ground model from the file's classes (26 107 of its 110 000 points are class 2); the
    # Willamette crosses the north of the scene: few returns, so a void read as water
    gm = m.ground
    assert gm["source"] == "classes" and 0.2 < gm["ground_share"] < 0.3
    dtm = sc.rasters["dtm"]
    inside = np.isfinite(dtm)
    assert inside.mean() > 0.85 and 0.15 < gm["filled_share"] < 0.45
    assert 115 < np.median(dtm[inside]) < 145 and np.nanmedian(sc.rasters["height"] - dtm) > -0.05
    assert 0.2 < np.mean(sc.rasters["water_evidence"][inside] > 0.5) < 0.5
    # co-registration: the points' own RGB matches the warped orthophoto best at zero offset
    import laspy

    from lightning_trav.data.raw.lidar import read_lidar

    src = real_data / "autzen"
    las = laspy.read(src / "autzen_trim.laz")
    pts = read_lidar(src / "autzen_trim.laz")
    g = sc.grid.scaled(m.img_factor)
    r, c = g.world_to_cell(pts.x, pts.y)
    ok = g.contains_cell(r, c)
    red = np.asarray(las.red, float)[ok]

    def corr(dr: int, dc: int) -> float:
        v = sc.rgb[0][np.clip(r[ok] + dr, 0, g.height - 1), np.clip(c[ok] + dc, 0, g.width - 1)].astype(float)
        keep = v > 0
        return float(np.corrcoef(red[keep], v[keep])[0, 1])

    c0 = corr(0, 0)
    assert c0 > 0.95 and all(c0 > corr(dr, dc) for dr, dc in ((3, 0), (-3, 0), (0, 3), (0, -3)))


def test_synth_end_to_end(tmp_path, capsys):
    synth = pytest.importorskip("lightning_trav.synth.world")
    from lightning_trav.synth.config import SynthConfig

    cfg = SynthConfig(n_scenes=1, seed=3, size_m=150.0)
    synth.generate_world(cfg, tmp_path / "raw", workers=1, progress=False)
    out = tmp_path / "scenes"
    assert cli(["--raw", str(tmp_path / "raw"), "--out", str(out), "--no-progress"]) == 0
    sc = load_scene(list_scenes(out)[0])
    assert sc.meta.labeled and sc.meta.n_trajectories > 0
    assert sc.rasters["valid"].mean() > 0.9
    assert sc.meta.img_factor * 0.3 == pytest.approx(sc.meta.g_res)


def test_g_res_override_and_min_points(tmp_path):
    raw = tmp_path / "raw"
    write_scene(raw, "s", 0, osm=False, traces=None)
    out = tmp_path / "a"
    # --g-res is kept exactly; the imagery resolution bends to a whole number of pixels per cell
    assert cli(["--raw", str(raw), "--out", str(out), "--require", "lidar,imagery", "--no-progress",
                "--g-res", "2.2"]) == 0
    m = load_scene(out / "s").meta
    assert m.g_res == pytest.approx(2.2) and m.img_factor == 4 and m.img_res == pytest.approx(0.55)
    assert m.extra["g_res_from"] == "override"
    # 30 points per cell at 5 pts/m2: sqrt(6) = 2.45 m -> 5 pixels of 0.5 m
    out = tmp_path / "b"
    assert cli(["--raw", str(raw), "--out", str(out), "--require", "lidar,imagery", "--no-progress",
                "--min-points", "30"]) == 0
    m = load_scene(out / "s").meta
    assert m.g_res == pytest.approx(2.5) and m.img_factor == 5


def test_southern_hemisphere_scene_end_to_end(tmp_path, capsys):
    # A LiDAR scene near Santiago de Chile: raw files in WGS84 / UTM 19S, prepared end to end.
    from lightning_trav.geo.crs import to_wgs84
    from lightning_trav.synth.config import SynthConfig
    from lightning_trav.synth.world import generate_world

    cfg = SynthConfig(n_scenes=1, seed=5, size_m=90.0, density=4.0, lon0=-70.65, lat0=-33.45)
    generate_world(cfg, tmp_path / "raw", workers=1, progress=False)
    out = tmp_path / "scenes"
    assert cli(["--raw", str(tmp_path / "raw"), "--out", str(out), "--no-progress"]) == 0
    sc = load_scene(list_scenes(out)[0])
    g = sc.grid
    assert g.crs.to_epsg() == 32719  # WGS 84 / UTM 19S: false northing 10 000 km
    left, bottom, right, top = g.bounds
    lon, lat = to_wgs84(g.crs, np.array([left, right]), np.array([bottom, top]))
    assert -70.66 < lon[0] < lon[1] < -70.63 and -33.46 < lat[0] < lat[1] < -33.43
    assert sc.rasters["valid"].mean() > 0.9 and sc.meta.labeled and sc.meta.n_trajectories > 0
    for t in sc.trajectories:  # the driven traces land inside the scene, not 10 000 km away
        x, y = t["xy"][:, 0], t["xy"][:, 1]
        assert left <= x.min() and x.max() <= right and bottom <= y.min() and y.max() <= top
    # OSM (lon/lat) lands on the LiDAR grid: the mapped ways are rasterised inside the scene
    assert sum(int(sc.rasters[k].sum()) for k in ("osm_road", "osm_track", "osm_path")) > 0
