"""Cases 5-7 and 9 (prepare): the index keeps every scene, fingerprints, per-scene faults, bad options."""

from __future__ import annotations

import errno
import json
import multiprocessing
import os
import signal
from pathlib import Path

import pytest

from lightning_trav.data.prepare import build_scene as prepare_scene
from lightning_trav.data.prepare import steps as prepare_steps
from lightning_trav.data.prepare.cli import cli
from lightning_trav.data.prepare.workers import run_jobs
from lightning_trav.data.scene import list_scenes, load_scene, read_meta
from tests.helpers.raw_data import write_raw_scene
from tests.reliability.cli_process import prepare_args

pytestmark = pytest.mark.timeout(120)


def _index(out: Path) -> list[str]:
    return [e["id"] for e in json.loads((out / "index.json").read_text())["scenes"]]


@pytest.fixture()
def two_raws(tmp_path: Path) -> tuple[Path, Path]:
    write_raw_scene(tmp_path / "raw1", "a", 0)
    write_raw_scene(tmp_path / "raw2", "b", 1)
    return tmp_path / "raw1", tmp_path / "raw2"


def test_index_keeps_earlier_scenes_over_another_raw_folder_and_a_failed_run(two_raws, tmp_path, capsys):
    raw1, raw2 = two_raws
    out = tmp_path / "scenes"
    assert cli(prepare_args(raw1, out)) == 0
    assert cli(prepare_args(raw2, out)) == 0
    assert _index(out) == ["a", "b"]  # before: ["b"], the earlier raw folder's scene dropped
    bad = tmp_path / "raw3"
    write_raw_scene(bad, "c", 2)
    (bad / "pointcloud" / "c.laz").write_bytes((bad / "pointcloud" / "c.laz").read_bytes()[:300])  # truncated
    capsys.readouterr()
    assert cli(prepare_args(bad, out)) == 2
    err = capsys.readouterr().err
    assert f"error: {bad / 'pointcloud' / 'c.laz'}: " in err
    assert _index(out) == ["a", "b"]  # before: [] after a failed run
    assert [p.name for p in list_scenes(out)] == ["a", "b"]


def test_rerun_rebuilds_changed_or_incomplete_scenes(two_raws, tmp_path, capsys):
    raw1, _ = two_raws
    out = tmp_path / "scenes"
    assert cli(prepare_args(raw1, out)) == 0
    fp = read_meta(out / "a").extra["fingerprint"]
    assert fp["inputs"]["lidar"][0][0] == "a.laz" and fp["options"]["g_res"] is None
    capsys.readouterr()
    assert cli(prepare_args(raw1, out)) == 0
    assert "(1 already done" in capsys.readouterr().out
    (out / "a" / "slope.tif").unlink()  # incomplete: rebuilt (before: "already done", fit: missing raster)
    assert cli(prepare_args(raw1, out)) == 0
    assert "(0 already done" in capsys.readouterr().out
    load_scene(out / "a")
    assert cli(prepare_args(raw1, out, "--g-res", "4")) == 0  # other options (before: 2 m scene kept)
    assert read_meta(out / "a").g_res == 4.0
    las = raw1 / "pointcloud" / "a.laz"
    st = las.stat()
    os.utime(las, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))  # a changed input
    capsys.readouterr()
    assert cli(prepare_args(raw1, out, "--g-res", "4")) == 0
    assert "(0 already done" in capsys.readouterr().out
    assert read_meta(out / "a").extra["fingerprint"]["inputs"]["lidar"][0][2] == st.st_mtime_ns + 10**9


def test_one_failing_scene_is_reported_and_the_others_finish(tmp_path, capsys):
    raw, out = tmp_path / "raw", tmp_path / "scenes"
    write_raw_scene(raw, "good", 0)
    write_raw_scene(raw, "stray", 1, stray=10)  # ten points 300 km away (before: a huge allocation)
    write_raw_scene(raw, "index.json", 2)  # a stem that would overwrite the index
    assert cli(prepare_args(raw, out)) == 2
    err = capsys.readouterr().err
    lines = [x for x in err.splitlines() if x.startswith("error: ")]
    assert len(lines) == 2
    assert any("stray far-away points" in x and "stray.laz" in x for x in lines)
    assert any("scene id 'index.json' is reserved" in x for x in lines)
    assert _index(out) == ["good"] and (out / "index.json").is_file()


def test_an_unexpected_exception_in_one_scene_is_a_bug_with_its_traceback(tmp_path, capsys, monkeypatch):
    raw, out = tmp_path / "raw", tmp_path / "scenes"
    write_raw_scene(raw, "a", 0)
    write_raw_scene(raw, "b", 1)
    real = prepare_scene.build_scene

    def flaky(scene_id, *args, **kw):
        if scene_id == "a":
            raise ZeroDivisionError("a bug")
        return real(scene_id, *args, **kw)

    monkeypatch.setattr(prepare_scene, "build_scene", flaky)
    assert cli(prepare_args(raw, out)) == 1
    err = capsys.readouterr().err
    assert "bug: scene a failed with an unexpected exception" in err and "Traceback" in err
    assert "ZeroDivisionError: a bug" in err
    assert _index(out) == ["b"]


def test_a_full_disk_is_one_error_line_per_scene(tmp_path, capsys, monkeypatch):
    raw, out = tmp_path / "raw", tmp_path / "scenes"
    write_raw_scene(raw, "a", 0)

    def full(path, *a, **kw):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    monkeypatch.setattr(prepare_steps, "write_geotiff", full)
    assert cli(prepare_args(raw, out)) == 2
    err = [x for x in capsys.readouterr().err.strip().splitlines() if x.startswith("error:")]
    assert len(err) == 1 and err[0].endswith("/height.tif: No space left on device (the disk is full)")
    assert not [p for p in out.iterdir() if ".partial-" in p.name] and _index(out) == []


def test_a_full_disk_under_gdal_names_the_file_and_the_full_disk(tmp_path, capsys, monkeypatch):
    """GDAL's own failure on a full disk, as rasterio raises it (measured on a 100 kB tmpfs)."""
    import rasterio
    from rasterio._err import CPLE_AppDefinedError
    from rasterio.errors import RasterioIOError

    from lightning_trav.geo import raster_io

    raw, out = tmp_path / "raw", tmp_path / "scenes"
    write_raw_scene(raw, "a", 0)
    real_open = rasterio.open

    class FullDisk:
        def __init__(self, ds) -> None:
            self.ds = ds

        def __enter__(self):
            return self

        def __exit__(self, *exc) -> None:
            self.ds.close()

        def write(self, arr) -> None:
            try:
                raise CPLE_AppDefinedError(3, 1, "TIFFAppendToStrip:Write error at scanline 256")
            except CPLE_AppDefinedError as exc:
                raise RasterioIOError("Write failed. See previous exception for details.") from exc

    def opener(fp, mode="r", *a, **kw):
        ds = real_open(fp, mode, *a, **kw)
        return FullDisk(ds) if mode == "w" else ds

    monkeypatch.setattr(rasterio, "open", opener)
    monkeypatch.setattr(raster_io, "free_bytes", lambda folder: 4096, raising=False)
    assert cli(prepare_args(raw, out)) == 2
    err = [x for x in capsys.readouterr().err.strip().splitlines() if x.startswith("error:")]
    # before: "error: Write failed. See previous exception for details."
    assert len(err) == 1 and err[0].endswith("/height.tif: No space left on device (the disk is full)"), err
    assert not [p for p in out.iterdir() if ".partial-" in p.name] and _index(out) == []
    # with room on the disk, a GDAL write error stays GDAL's own message
    monkeypatch.setattr(raster_io, "free_bytes", lambda folder: 1 << 30, raising=False)
    assert cli(prepare_args(raw, out)) == 2
    err = [x for x in capsys.readouterr().err.strip().splitlines() if x.startswith("error:")]
    assert err == ["error: Write failed. See previous exception for details."]


def _work(key: str) -> str:
    if key == "oom":
        os.kill(os.getpid(), signal.SIGKILL)  # as the out-of-memory killer would
    return key.upper()


def test_a_killed_worker_is_reported_for_its_scene_only():
    ctx = multiprocessing.get_context("fork")  # the scheduler is the same for every start method
    outcomes = {o.key: o for o in run_jobs([(k, (k,)) for k in ("a", "oom", "b")], _work, 2, ctx)}
    assert outcomes["a"].value == "A" and outcomes["b"].value == "B"
    assert outcomes["oom"].value is None
    assert outcomes["oom"].error == "oom: worker process killed by SIGKILL (e.g. by the out-of-memory killer); " \
                                    "rerun to retry this scene"


@pytest.mark.parametrize(("args", "message"), [
    (["--g-res", "nan"], "error: --g-res: must be a positive finite number, got nan"),
    (["--g-res", "-1"], "error: --g-res: must be a positive finite number, got -1.0"),
    (["--trace-filter", "foo=1"], "error: --trace-filter: unknown key 'foo' (choose from min_vehicle_speed,"),
    (["--trace-filter", "min_length_m=abc"], "error: --trace-filter: min_length_m='abc' is not a finite number"),
    (["--trace-filter", "min_points=2.5"], "error: --trace-filter: min_points=2.5 is not a int"),
    (["--workers", "0"], "error: --workers: must be >= 1, got 0"),
])
def test_bad_options_are_one_line(two_raws, tmp_path, capsys, args, message):
    assert cli(prepare_args(two_raws[0], tmp_path / "scenes", *args)) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(message)


def test_tiny_g_res_is_a_size_error_not_a_memory_error(two_raws, tmp_path, capsys):
    assert cli(prepare_args(two_raws[0], tmp_path / "scenes", "--g-res", "1e-3")) == 2
    err = capsys.readouterr().err
    assert "LiDAR cells at G_res 0.001" in err and "raise --g-res or --max-cells" in err


def test_out_naming_a_file_or_unwritable_place(two_raws, tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert cli(prepare_args(two_raws[0], f)) == 2
    assert capsys.readouterr().err.strip() == f"error: {f}: exists and is not a folder"
    assert cli(prepare_args(two_raws[0], f / "sub")) == 2
    assert capsys.readouterr().err.strip() == f"error: {f / 'sub'}: Not a directory"
