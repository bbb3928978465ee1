"""Fixtures of the deploy tests: a tiny torch-free ONNX model."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.deploy.onnx_models import make_tiny_onnx


@pytest.fixture(scope="session")
def tiny_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A dynamic-shape tiny ONNX model with image_scale 2 and G_res 1 m (matches prepared_scenes)."""
    return make_tiny_onnx(tmp_path_factory.mktemp("onnx") / "tiny.onnx")
