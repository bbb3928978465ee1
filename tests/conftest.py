"""Shared fixtures: tiny prepared scenes and the path to the real samples."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("WANDB_MODE", "offline")
os.environ.setdefault("WANDB_SILENT", "true")

REAL_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "real"


@pytest.fixture(scope="session")
def prepared_scenes(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Root folder of 4 tiny prepared scenes (64 x 64 cells at 1 m, imagery x2) with index.json."""
    from tests.helpers.scenes import make_prepared_scenes

    root = tmp_path_factory.mktemp("scenes")
    make_prepared_scenes(root, n_scenes=4, size=64, seed=0, img_factor=2)
    return root


@pytest.fixture(scope="session")
def real_data() -> Path:
    """The real samples in ../shared/data/real; skips when absent (a user's clone lacks them)."""
    if not REAL_DATA.is_dir():
        pytest.skip(f"real samples not found at {REAL_DATA} (only present in the team's workspace)")
    return REAL_DATA
