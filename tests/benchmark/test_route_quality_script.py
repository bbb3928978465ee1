"""benchmarks/route_quality.sh's run options, with a stand-in interpreter that records what it is asked to run."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "benchmarks" / "route_quality.sh"

# Stand-in for PY: records every `-m lightning_trav <cmd>`; a fit leaves its last.ckpt, stdin scripts are skipped.
FAKE_PY = """#!/usr/bin/env bash
if [ "$1" = "-m" ]; then
  echo "$3 $*" >> "$CALLS"
  if [ "$3" = fit ]; then
    while [ $# -gt 0 ]; do
      if [ "$1" = --trainer.default_root_dir ]; then mkdir -p "$2/checkpoints"; : > "$2/checkpoints/last.ckpt"; fi
      shift
    done
  fi
else
  cat > /dev/null
fi
"""


def _run(tmp_path: Path, **env: str) -> tuple[subprocess.CompletedProcess, list[str]]:
    out = tmp_path / "out"
    for world in ("train", "unseen"):  # prepared worlds: the script does not rebuild them
        (out / world / "scenes").mkdir(parents=True, exist_ok=True)
        (out / world / "scenes" / "index.json").write_text("{}")
    py = tmp_path / "py"
    py.write_text(FAKE_PY)
    py.chmod(0o755)
    calls = tmp_path / "calls.txt"
    calls.write_text("")
    full = {**os.environ, "PY": str(py), "CALLS": str(calls), "SEEDS": "0 1", "JOBS": "1", **env}
    proc = subprocess.run(["bash", str(SCRIPT), str(out)], env=full, capture_output=True, text=True, timeout=60)
    return proc, calls.read_text().splitlines()


def _fitted(calls: list[str]) -> list[str]:
    dirs = [c.split("--trainer.default_root_dir ", 1)[1].split()[0] for c in calls if c.startswith("fit ")]
    return sorted(Path(d).name for d in dirs)


def test_variants_only_with_fits_only_trains_just_the_variants_and_scores_nothing(tmp_path: Path) -> None:
    proc, calls = _run(tmp_path, VARIANTS="lever=configs/decoupled.yaml", VARIANTS_ONLY="1", FITS_ONLY="1")
    assert proc.returncode == 0, proc.stderr
    assert _fitted(calls) == ["lever_s0", "lever_s1"]  # not the default recipe's train_s0, train_s1
    assert not [c for c in calls if c.startswith("benchmark ")]
    # a later run with the default recipe skips the variants' finished fits
    proc, calls = _run(tmp_path, VARIANTS="lever=configs/decoupled.yaml", FITS_ONLY="1")
    assert proc.returncode == 0, proc.stderr
    assert _fitted(calls) == ["train_s0", "train_s1"]


def test_bad_run_options_are_refused_before_anything_runs(tmp_path: Path) -> None:
    for env, msg in (({"VARIANTS_ONLY": "yes"}, "VARIANTS_ONLY"), ({"FITS_ONLY": "2"}, "FITS_ONLY"),
                     ({"VARIANTS_ONLY": "1"}, "needs VARIANTS"), ({"BENCH": "../elsewhere"}, "BENCH")):
        proc, calls = _run(tmp_path, **env)
        assert proc.returncode == 2 and msg in proc.stderr and proc.stderr.startswith("error: "), (env, proc.stderr)
        assert calls == []
