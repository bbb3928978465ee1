"""Running `prepare` on the tiny raw scenes of ``tests.helpers.raw_data``: its arguments, and as a real process."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def prepare_args(raw: Path, out: Path, *extra: str) -> list[str]:
    """`prepare` arguments that keep these tiny scenes (a 40 m trace is short) and no progress bar."""
    return ["--raw", str(raw), "--out", str(out), "--no-progress", "--trace-filter", "min_length_m=20", *extra]


def start_cli(args: list[str], **kw) -> subprocess.Popen:
    """``python -m lightning_trav ARGS`` as a real process, this worktree first on the path."""
    env = {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    return subprocess.Popen([sys.executable, "-m", "lightning_trav", *args], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)
