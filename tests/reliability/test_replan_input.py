"""Cases 3, 8 (costmap CRS) and 11: the replanning loop survives any line; arguments that cannot work."""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from lightning_trav_deploy import replan
from lightning_trav_deploy.replan import Replanner, serve
from rasterio.crs import CRS

from lightning_trav import InputError
from lightning_trav.geo.grid import SceneGrid
from lightning_trav.runtime.costmap_io import write_costmaps
from tests.deploy.test_replan import GRID, corridor_costmap, world
from tests.reliability.cli_process import start_cli

pytestmark = pytest.mark.timeout(120)
ROOT = Path(__file__).resolve().parents[2]


def _pose_goal() -> list[bytes]:
    (px, py), (gx, gy) = world(20, 2), world(20, 57)
    return [json.dumps({"type": "pose", "x": px, "y": py}).encode(),
            json.dumps({"type": "goal", "x": gx, "y": gy}).encode()]


def _serve_bytes(data: bytes, planner: Replanner | None = None) -> list[dict]:
    stdin = io.TextIOWrapper(io.BytesIO(data), encoding="utf-8", errors="strict")  # a strict UTF-8 locale
    stdout = io.StringIO()
    assert serve(planner or Replanner(corridor_costmap(), GRID, k=1), stdin, stdout) == 0
    return [json.loads(x) for x in stdout.getvalue().splitlines()]


def test_any_line_gets_one_reply_and_the_loop_goes_on(monkeypatch):
    monkeypatch.setattr(replan, "MAX_LINE_BYTES", 4096)
    pose, goal = _pose_goal()
    lines = [
        b"[" * 2048,  # before: RecursionError, exit 1
        pose + b" \xff\xfe",  # invalid UTF-8 (before: UnicodeDecodeError lost the buffer's good lines)
        pose,
        b'{"type": "obstacle", "x": [[[[1]]]], "y": 0, "radius": 1}',
        b'{"type": "pose", "x": "abc", "y": 1}',
        b"x" * 10_000,  # over-long
        b'{"type": "goal", "x": 1e400, "y": 0}',
        goal,
    ]
    replies = _serve_bytes(b"\n".join(lines) + b"\n")
    assert [r["type"] for r in replies] == ["error", "error", "ack", "error", "error", "error", "error", "route"]
    msgs = [r.get("message", "") for r in replies]
    assert msgs[0] == "message: JSON nested too deeply"
    assert msgs[1] == "message: invalid UTF-8 at byte " + str(len(pose) + 1)
    assert "'x' must be a number" in msgs[3] and "'x' must be a number" in msgs[4]
    assert msgs[5] == "message: line longer than 4096 bytes, skipped"
    assert "non-finite" in msgs[6]
    assert replies[-1]["routes"][0]["utm"][0] == pytest.approx(list(world(20, 2)))


def test_reply_reports_snapping():
    cost = corridor_costmap()
    cost[20, 1:4] = 1.0  # the pose falls on a lethal cell
    replies = _serve_bytes(b"\n".join(_pose_goal()) + b"\n", Replanner(cost, GRID, k=1, snap_radius_m=3.0))
    snapped = replies[-1]["snapped"]
    assert snapped["goal"] is None
    assert snapped["pose"]["distance_m"] == pytest.approx(1.0)
    start = replies[-1]["routes"][0]["utm"][0]
    assert snapped["pose"]["utm"] == pytest.approx(start, abs=1e-3)
    assert np.hypot(*(np.array(start) - world(20, 2))) == pytest.approx(1.0)  # the route starts there
    plain = _serve_bytes(b"\n".join(_pose_goal()) + b"\n")
    assert plain[-1]["snapped"] == {"pose": None, "goal": None}


def _costmap(tmp_path: Path, crs: int = 26910) -> Path:
    grid = GRID if crs == 26910 else SceneGrid(CRS.from_epsg(crs), -123.0, 44.0, 1e-5, 60, 40)
    f, _ = write_costmaps(tmp_path, corridor_costmap(), grid)
    return f


def _replan(args: list[str], **kw) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "LC_ALL": "C.UTF-8", "PYTHONUTF8": "0"}
    return subprocess.Popen([sys.executable, "-m", "lightning_trav_deploy.replan",
            *args], cwd=ROOT, env=env, stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, **kw)


def test_real_process_strict_locale_and_a_closed_stdout(tmp_path):
    cm = _costmap(tmp_path)
    pose, goal = _pose_goal()
    p = _replan(["--costmap", str(cm)])
    out, err = p.communicate(b"\n".join([pose, b"\xc3\x28", b"[" * 2048, goal]) + b"\n", timeout=60)
    assert p.returncode == 0, err
    assert [json.loads(x)["type"] for x in out.decode().splitlines()] == ["ack", "error", "error", "route"]
    # a reader that goes away: the service stops quietly (before: BrokenPipeError traceback)
    p = _replan(["--costmap", str(cm)])
    p.stdout.close()
    _, err = p.communicate(b"\n".join([pose, goal] * 50) + b"\n", timeout=60)
    assert p.returncode == 0 and b"Traceback" not in err and b"stdout closed" in err


def test_stdout_closed_from_the_start_is_one_line(tmp_path):
    # before: AttributeError traceback ('NoneType' object has no attribute 'write'), exit 1
    cm = _costmap(tmp_path)
    p = start_cli(["replan", "--costmap", str(cm)], stdin=subprocess.PIPE, preexec_fn=lambda: os.close(1))
    _, err = p.communicate("\n".join(x.decode() for x in _pose_goal()) + "\n", timeout=60)
    assert p.returncode == 2
    assert err.strip().splitlines() == [
        "error: stdout: closed; replan writes its replies there (redirect it, e.g. > replies.jsonl)"]


def test_ctrl_c_exits_130_quietly(tmp_path):
    # before: a KeyboardInterrupt traceback (and death by SIGINT)
    cm = _costmap(tmp_path)
    p = start_cli(["replan", "--costmap", str(cm)], stdin=subprocess.PIPE)
    p.stdin.write(_pose_goal()[0].decode() + "\n")
    p.stdin.flush()
    assert json.loads(p.stdout.readline())["type"] == "ack"  # serving: waiting for the next message
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130 and "Traceback" not in err and len(err.strip().splitlines()) <= 1, err


def test_geographic_costmap_is_rejected(tmp_path, capsys):
    cm = _costmap(tmp_path, crs=4326)
    assert replan.cli(["--costmap", str(cm)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (f"error: {cm}: costmap CRS EPSG:4326 is geographic (degrees); planning needs a projected CRS "
                   f"in metres (reproject it, e.g. to UTM)")
    grid = SceneGrid(CRS.from_epsg(4326), -123.0, 44.0, 1e-5, 60, 40)
    with pytest.raises(InputError, match="geographic"):
        Replanner(corridor_costmap(), grid)


@pytest.mark.parametrize(("args", "text"), [
    (["--k", "0"], "argument --k: must be at least 1 route, got 0"),
    (["--spacing", "0"], "argument --spacing: must be > 0 m, got 0"),
    (["--snap-radius", "-1"], "argument --snap-radius: must be >= 0 m, got -1"),
    (["--spacing", "nan"], "argument --spacing: must be > 0 m, got nan"),
])
def test_arguments_that_cannot_work_are_rejected_at_parsing(tmp_path, capsys, args, text):
    with pytest.raises(SystemExit) as exc:
        replan.cli(["--costmap", str(tmp_path / "unused.tif"), *args])
    assert exc.value.code == 2 and text in capsys.readouterr().err
    with pytest.raises(InputError):
        Replanner(corridor_costmap(), GRID, **{"k": 0} if "--k" in args else {"spacing_m": 0.0}
                  if "--spacing" in args else {"snap_radius_m": -1.0})
