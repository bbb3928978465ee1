"""Case 1: one writer per output folder; stale staging folders removed only when their owner is gone."""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path

import pytest

from lightning_trav.output_dirs import LOCK_NAME, folder_lock, remove_stale_partials, staged_dir
from tests.helpers.raw_data import write_raw_scene
from tests.reliability.cli_process import prepare_args, start_cli

pytestmark = pytest.mark.timeout(120)


def _lock_busy(path: Path) -> bool:
    import fcntl

    fd = os.open(path, os.O_RDWR)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return False
    except BlockingIOError:
        return True
    finally:
        os.close(fd)


def _wait_for(pred, proc, timeout: float = 60.0) -> None:
    end = time.monotonic() + timeout
    while not pred():
        assert proc.poll() is None, f"run ended early: {proc.communicate()}"
        if time.monotonic() >= end:  # a bounded wait, not a timing target
            pytest.fail("timed out waiting for the run")
        time.sleep(0.005)


def test_second_prepare_into_the_same_out_exits_2_and_keeps_the_first_intact(tmp_path):
    raw1, raw2, out = tmp_path / "raw1", tmp_path / "raw2", tmp_path / "scenes"
    for k, sid in enumerate(("a", "b")):
        write_raw_scene(raw1, sid, k)
    write_raw_scene(raw2, "c", 2)
    first = start_cli(["prepare", *prepare_args(raw1, out)])
    try:
        # stop the first run while it holds the folder and is staging a scene
        _wait_for(lambda: out.is_dir() and any(p.name.endswith(".lock") and ".partial-" in p.name
                                               for p in out.iterdir()), first)
        os.kill(first.pid, signal.SIGSTOP)
        live = [p for p in out.iterdir() if ".partial-" in p.name]
        assert _lock_busy(out / LOCK_NAME)
        second = start_cli(["prepare", *prepare_args(raw2, out)])
        _, err = second.communicate(timeout=60)
        assert second.returncode == 2
        want = (f"error: {out}: another prepare run (pid {first.pid}) is writing into this folder; wait for it "
                f"to finish or choose another output folder")
        assert err.strip().splitlines() == [want]
        # a cleaner (as the next run would be) leaves the stopped owner's staging alone
        dead = out / ".zz.partial-1-dead"
        dead.mkdir()
        (out / ".yy.partial-2-dead.lock").write_text("")
        removed = remove_stale_partials(out)
        assert sorted(p.name for p in removed) == [".yy.partial-2-dead.lock", ".zz.partial-1-dead"]
        assert all(p.exists() for p in live)
    finally:
        os.kill(first.pid, signal.SIGCONT)
    _, err = first.communicate(timeout=90)
    assert first.returncode == 0, err
    from lightning_trav.data.scene import list_scenes, load_scene

    assert [p.name for p in list_scenes(out)] == ["a", "b"]
    for d in list_scenes(out):
        load_scene(d)  # every raster present: the second run neither deleted nor half-wrote a scene
    assert not [p for p in out.iterdir() if ".partial-" in p.name]
    assert json.loads((out / "index.json").read_text())["scenes"][1]["path"] == "b"


def test_staging_folder_of_a_live_owner_is_kept(tmp_path):
    with staged_dir(tmp_path / "scene") as stage:
        (stage / "x.tif").write_text("half")
        assert remove_stale_partials(tmp_path) == []
        assert stage.exists()
    assert (tmp_path / "scene" / "x.tif").read_text() == "half"
    assert [p.name for p in tmp_path.iterdir()] == ["scene"]


def test_failed_staging_leaves_the_target_as_it_was(tmp_path):
    (tmp_path / "scene").mkdir()
    (tmp_path / "scene" / "old.txt").write_text("old")
    with pytest.raises(RuntimeError), staged_dir(tmp_path / "scene") as stage:
        (stage / "new.txt").write_text("new")
        raise RuntimeError("boom")
    assert [p.name for p in tmp_path.iterdir()] == ["scene"]
    assert [p.name for p in (tmp_path / "scene").iterdir()] == ["old.txt"]


def test_benchmark_into_a_busy_results_folder_exits_2(tmp_path, prepared_scenes, capsys):
    from lightning_trav.benchmark.cli import cli

    out = tmp_path / "results"
    with folder_lock(tmp_path / f".results{LOCK_NAME}", out, "benchmark"):
        rc = cli(["--scenes", str(prepared_scenes), "--split", "all", "--methods", "uniform", "--out", str(out),
                  "--no-figures", "--no-progress"])
    assert rc == 2
    want = f"error: {out}: another benchmark run (pid {os.getpid()}) is writing into this folder"
    assert want in capsys.readouterr().err
    assert not out.exists()


def test_fit_into_a_busy_run_folder_exits_2(tmp_path, prepared_scenes, capsys):
    from tests.trainers.conftest import CONFIGS, SMALL, overlay, run_main

    run = tmp_path / "run"
    with folder_lock(run / LOCK_NAME, run, "fit"):
        rc, _, err = run_main(capsys, ["fit", "--config", CONFIGS / "default.yaml", "--config", overlay(run), *SMALL,
                                       "--data.init_args.scenes_root", prepared_scenes, "--trainer.fast_dev_run", "1"])
    assert rc == 2
    assert f"error: {run}: another fit run (pid {os.getpid()}) is writing into this folder" in err
    assert not (run / "ckpt").exists()


def test_finished_runs_remove_their_lock_files(tmp_path, prepared_scenes, capsys):
    # before: every benchmark left .<out>.lightning_trav.lock beside --out, every prepare SCENES/.lightning_trav.lock
    from lightning_trav.benchmark.cli import cli as benchmark
    from lightning_trav.data.prepare.cli import cli as prepare

    out = tmp_path / "results"
    assert benchmark(["--scenes", str(prepared_scenes), "--split", "all", "--methods", "uniform", "--out", str(out),
                      "--no-figures", "--no-progress"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results"]
    raw, scenes = tmp_path / "raw", tmp_path / "scenes"
    write_raw_scene(raw, "a", 0)
    assert prepare(prepare_args(raw, scenes)) == 0
    assert not (scenes / LOCK_NAME).exists()


def test_a_waiter_never_holds_a_lock_file_its_holder_removed(tmp_path, monkeypatch):
    from lightning_trav import output_dirs

    lock = tmp_path / ".x.lock"
    holder = folder_lock(lock, tmp_path, "x")
    holder.__enter__()
    real, raced = output_dirs._try_flock, []

    def racing(fd: int) -> bool:
        if not raced:  # the holder ends (removing the file) between the waiter's open and its flock
            raced.append(fd)
            holder.__exit__(None, None, None)
        return real(fd)

    monkeypatch.setattr(output_dirs, "_try_flock", racing)
    with folder_lock(lock, tmp_path, "x", wait_s=30):
        assert raced and lock.exists() and _lock_busy(lock)  # the path names the file this run holds
    assert not lock.exists()


@pytest.mark.parametrize("make", ["scratch_dir", "staged_dir"])
def test_a_signal_while_the_staging_lock_is_taken_leaves_nothing(tmp_path, monkeypatch, make) -> None:
    """SIGTERM (SystemExit in the main thread) right after the lock file is created: no lock file stays behind."""
    import fcntl

    from lightning_trav import output_dirs

    def interrupted(fd, op):
        raise SystemExit(143)

    monkeypatch.setattr(fcntl, "flock", interrupted)
    ctx = output_dirs.scratch_dir(tmp_path, "staging") if make == "scratch_dir" else output_dirs.staged_dir(
        tmp_path / "result")
    with pytest.raises(SystemExit), ctx:
        pass
    assert list(tmp_path.iterdir()) == []
