"""Case 4: killing `prepare --workers N` leaves no process (nor temp folder) behind; the next run finishes the job."""

from __future__ import annotations

import os
import shutil
import signal
import tempfile
import time
from pathlib import Path

import psutil
import pytest

from lightning_trav.data.scene import list_scenes
from tests.helpers.raw_data import write_raw_scene
from tests.reliability.cli_process import prepare_args, start_cli

pytestmark = pytest.mark.timeout(150)


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_killed_parallel_prepare_leaves_no_orphans(tmp_path, sig, monkeypatch):
    raw, out = tmp_path / "raw", tmp_path / "scenes"
    # the runs' system temp folder, where multiprocessing puts its own (short: it holds a socket)
    temp = Path(tempfile.mkdtemp(prefix="lt-orphans-", dir="/tmp" if os.path.isdir("/tmp") else None))
    monkeypatch.setenv("TMPDIR", str(temp))
    try:
        _kill_and_rerun(raw, out, temp, sig)
    finally:
        shutil.rmtree(temp, ignore_errors=True)


def _kill_and_rerun(raw: Path, out: Path, temp: Path, sig: int) -> None:
    for k in range(4):
        write_raw_scene(raw, f"s{k}", k, size=160.0)
    run = start_cli(["prepare", *prepare_args(raw, out, "--workers", "2")])
    end = time.monotonic() + 90
    while True:  # until a worker is staging a scene (workers create the staging locks)
        assert run.poll() is None, f"run ended before it was killed: {run.communicate()}"
        if time.monotonic() >= end:  # a bounded wait, not a timing target
            pytest.fail("workers never started")
        if out.is_dir() and any(p.name.endswith(".lock") and ".partial-" in p.name for p in out.iterdir()):
            break
        time.sleep(0.005)
    tree = psutil.Process(run.pid).children(recursive=True)  # fork server, workers, resource tracker
    server = [p for p in tree if "forkserver" in " ".join(_cmdline(p))]
    assert server and [p for p in tree if p.ppid() == server[0].pid], f"no worker under the fork server: {tree}"
    finished = sorted(p.name for p in out.iterdir() if not p.name.startswith("."))
    os.kill(run.pid, sig)
    end = time.monotonic() + 3.0  # the kernel kills them at once; building a scene takes longer
    while [p for p in tree if _running(p)] and time.monotonic() < end:
        time.sleep(0.01)
    assert not [p for p in tree if _running(p)], f"orphans: {[p for p in tree if _running(p)]}"
    run.communicate(timeout=30)
    assert run.returncode == (-sig if sig == signal.SIGKILL else 128 + sig)
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == finished  # none wrote on
    # the next run removes what the killed one was staging (and its temp folder) and prepares every scene
    again = start_cli(["prepare", *prepare_args(raw, out, "--workers", "2")])
    _, err = again.communicate(timeout=90)
    assert again.returncode == 0, err
    assert [p.name for p in list_scenes(out)] == ["s0", "s1", "s2", "s3"]
    assert not [p for p in out.iterdir() if ".partial-" in p.name]
    assert sorted(p.name for p in temp.iterdir()) == []  # before: a pymp-* folder per SIGKILLed run, forever


def _running(p: psutil.Process) -> bool:
    try:
        return p.status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


def _cmdline(p: psutil.Process) -> list[str]:
    try:
        return p.cmdline()
    except psutil.Error:
        return []
