"""Layers run one way: lightning_trav never imports export/ or deploy/; the torch-free layers never import torch.

The layers, bottom to top: geo -> data -> models/losses -> training; planning (torch-free) ->
benchmark; runtime (torch-free: ONNX session, model metadata, costmap IO) used by the benchmark,
export/ and deploy/; export/ and deploy/ on top. An import counts wherever it is written (lazy
imports in functions included), and so does a module named by a string literal given to
``importlib.import_module``, ``__import__`` or ``importlib.util.find_spec``.
"""

from __future__ import annotations

import ast
import functools
from pathlib import Path

import pytest
import tomllib

ROOT = Path(__file__).resolve().parents[1]
TORCH = ("torch", "torchvision", "lightning", "pytorch_lightning")
TORCH_FREE = ("lightning_trav/geo", "lightning_trav/planning", "lightning_trav/runtime", "deploy")
# export/ and deploy/ under their folder names and their installed names (pyproject's package-dir)
APPS = ("export", "deploy", "lightning_trav_export", "lightning_trav_deploy")
IMPORTERS = ("import_module", "__import__", "find_spec")
# Modules deploy/ and `lightning-trav --help` load on a machine without torch, with what they import when loaded.
LOADED_WITHOUT_TORCH = ("lightning_trav", "lightning_trav.main", "lightning_trav.data.channels",
                        "lightning_trav.data.scene")
INSTALLED_AS = {"lightning_trav_export": "export", "lightning_trav_deploy": "deploy"}


def imported_modules(path: Path) -> set[str]:
    """Every module an ``import``, ``from ... import`` or import call with a literal name in the file names."""
    mods = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            mods.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            mods.add(node.module)
        elif isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant):
            func = node.func.attr if isinstance(node.func, ast.Attribute) else getattr(node.func, "id", "")
            if func in IMPORTERS and isinstance(node.args[0].value, str):
                mods.add(node.args[0].value)
    return mods


def upward_edges(folder: str, forbidden: tuple[str, ...], root: Path = ROOT) -> list[str]:
    """``file: module`` for every import under ``folder`` of a module in (or below) ``forbidden``."""
    bad = []
    for path in sorted((root / folder).rglob("*.py")):
        for mod in sorted(imported_modules(path)):
            if mod.split(".")[0] in forbidden:
                bad.append(f"{path.relative_to(root)}: {mod}")
    return bad


def test_core_never_imports_export_or_deploy() -> None:
    assert upward_edges("lightning_trav", APPS) == []


@pytest.mark.parametrize("folder", TORCH_FREE)
def test_torch_free_layers(folder: str) -> None:
    assert upward_edges(folder, TORCH) == []


def test_an_added_upward_import_is_found(tmp_path) -> None:
    pkg = tmp_path / "lightning_trav" / "runtime"
    pkg.mkdir(parents=True)
    (pkg / "bad.py").write_text(
        "import importlib\n\n\ndef f():\n    from deploy.onboard import cli\n    import torch.nn\n"
        "    return importlib.import_module('lightning_trav_export.onnx_export')\n")
    assert upward_edges("lightning_trav", APPS, tmp_path) == [
        "lightning_trav/runtime/bad.py: deploy.onboard",
        "lightning_trav/runtime/bad.py: lightning_trav_export.onnx_export",
    ]
    assert upward_edges("lightning_trav/runtime", TORCH, tmp_path) == ["lightning_trav/runtime/bad.py: torch.nn"]


def installed_packages(root: Path = ROOT) -> tuple[set[str], set[str]]:
    """(packages pyproject.toml installs, packages the folders hold under their installed names)."""
    tool = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]
    folder_to_name = {src: name for name, src in tool.get("package-dir", {}).items()}
    found = set()
    for init in root.glob("*/**/__init__.py"):
        parts = init.parent.relative_to(root).parts
        if parts[0] in ("lightning_trav", *folder_to_name):
            found.add(".".join((folder_to_name.get(parts[0], parts[0]), *parts[1:])))
    return set(tool["packages"]), found


def test_every_package_is_installed_and_no_generic_top_level_name() -> None:
    listed, found = installed_packages()
    assert listed == found
    top_level = {name.split(".")[0] for name in listed}
    assert top_level == {"lightning_trav", "lightning_trav_export", "lightning_trav_deploy"}


def load_time_imports(path: Path) -> frozenset[str]:
    """Modules the file imports when it is loaded (not inside functions), with ``from m import x`` as m and m.x."""
    return _load_time_imports(path.read_text())


@functools.cache
def _load_time_imports(source: str) -> frozenset[str]:
    mods: set[str] = set()

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
                continue
            if isinstance(child, ast.Import):
                mods.update(a.name for a in child.names)
            elif isinstance(child, ast.ImportFrom) and child.level == 0 and child.module:
                mods.add(child.module)
                mods.update(f"{child.module}.{a.name}" for a in child.names)
            visit(child)

    visit(ast.parse(source))
    return frozenset(mods)


@functools.cache
def project_modules(root: Path = ROOT) -> dict[str, Path]:
    """Module name -> file, for lightning_trav, export/ and deploy/ (folder names as module names)."""
    out = {}
    for top in ("lightning_trav", "export", "deploy"):
        for path in (root / top).rglob("*.py"):
            parts = path.relative_to(root).with_suffix("").parts
            out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def torch_chain(module: str, root: Path = ROOT) -> list[str]:
    """The chain of load-time imports from ``module`` to torch or lightning (empty: it loads without them)."""
    files = project_modules(root)

    def loads(name: str) -> list[str]:
        # importing a.b.c runs a, a.b and a.b.c
        top, *rest = name.split(".")
        parts = [INSTALLED_AS.get(top, top), *rest]
        return [".".join(parts[:i]) for i in range(1, len(parts) + 1)]

    seen, stack = set(), [[module]]
    while stack:
        chain = stack.pop()
        for mod in loads(chain[-1]):
            if mod.split(".")[0] in TORCH:
                return [*chain[:-1], mod] if mod != chain[-1] else chain
            if mod in seen or mod not in files:
                continue
            seen.add(mod)
            stack.extend([*chain[:-1], mod, imp] for imp in sorted(load_time_imports(files[mod])))
    return []


def torch_free_modules(root: Path = ROOT) -> list[str]:
    """Every module of the torch-free folders and the modules deploy/ and ``--help`` load."""
    mods = project_modules(root)
    free = [m for m, path in mods.items() if any(path.is_relative_to(root / f) for f in TORCH_FREE)]
    return sorted({*free, *(m for m in LOADED_WITHOUT_TORCH if m in mods)})


def test_torch_free_modules_load_no_torch_through_their_imports() -> None:
    chains = {m: torch_chain(m) for m in torch_free_modules()}
    assert len(chains) > 20
    assert {m: c for m, c in chains.items() if c} == {}


def test_a_torch_import_two_modules_down_is_found(tmp_path) -> None:
    for name, text in {
        "lightning_trav/__init__.py": "",
        "lightning_trav/geo/__init__.py": "",
        "lightning_trav/geo/grid.py": "from lightning_trav.data import helpers\n",
        "lightning_trav/data/__init__.py": "",
        "lightning_trav/data/helpers.py": "import numpy\n\n\ndef f():\n    import torch\n",
        "lightning_trav/data/tensors.py": "import torch.nn\n",
    }.items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text(text)
    assert torch_chain("lightning_trav.geo.grid", tmp_path) == []  # a lazy import does not load torch
    (tmp_path / "lightning_trav/data/__init__.py").write_text("from lightning_trav.data.tensors import x\n")
    assert torch_chain("lightning_trav.geo.grid", tmp_path) == [
        "lightning_trav.geo.grid", "lightning_trav.data", "lightning_trav.data.tensors", "torch"]
