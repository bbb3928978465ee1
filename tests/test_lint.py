"""ruff check with the project's config (pyproject.toml: E, F, W, I, D; 120 columns) finds nothing."""

from __future__ import annotations

import importlib.util
import subprocess
import sys

import pytest

from tests.helpers.installed import ROOT

PATHS = ("lightning_trav", "export", "deploy", "tests", "benchmarks")


@pytest.mark.skipif(importlib.util.find_spec("ruff") is None, reason="ruff not installed (the dev extra has it)")
def test_ruff_finds_nothing() -> None:
    proc = subprocess.run([sys.executable, "-m", "ruff", "check", "--no-cache", "--output-format", "concise", *PATHS],
                          cwd=ROOT, capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-1000:]
