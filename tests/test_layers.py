"""Layers run one way: lightning_trav never imports export/ or deploy/; the torch-free layers never import torch."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TORCH = ("torch", "torchvision", "lightning", "pytorch_lightning")
TORCH_FREE = ("lightning_trav/geo", "lightning_trav/planning", "lightning_trav/runtime", "deploy")


def imported_modules(path: Path) -> set[str]:
    """Every module an ``import`` or ``from ... import`` in the file names (lazy imports included)."""
    mods = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            mods.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            mods.add(node.module)
    return mods


def upward_edges(folder: str, forbidden: tuple[str, ...], root: Path = ROOT) -> list[str]:
    """``file: module`` for every import under ``folder`` of a module in (or below) ``forbidden``."""
    bad = []
    for path in sorted((root / folder).rglob("*.py")):
        for mod in imported_modules(path):
            if mod.split(".")[0] in forbidden:
                bad.append(f"{path.relative_to(root)}: {mod}")
    return bad


def test_core_never_imports_export_or_deploy() -> None:
    assert upward_edges("lightning_trav", ("export", "deploy")) == []


@pytest.mark.parametrize("folder", TORCH_FREE)
def test_torch_free_layers(folder: str) -> None:
    assert upward_edges(folder, TORCH) == []


def test_an_added_upward_import_is_found(tmp_path) -> None:
    pkg = tmp_path / "lightning_trav" / "runtime"
    pkg.mkdir(parents=True)
    (pkg / "bad.py").write_text("def f():\n    from deploy.onboard import cli\n    import torch.nn\n")
    assert upward_edges("lightning_trav", ("export", "deploy"), tmp_path) == ["lightning_trav/runtime/bad.py: deploy.onboard"]
    assert upward_edges("lightning_trav/runtime", TORCH, tmp_path) == ["lightning_trav/runtime/bad.py: torch.nn"]
