"""The commands of ``lightning-trav``: entry points of the group ``lightning_trav.commands``.

pyproject.toml registers every command, the core's and those of ``export/`` and ``deploy/``, as
``name = "module:function [extra]"``. The core finds them in the installed metadata, so it lists
and runs the exporter and the robot's commands without importing them. Listing imports no
command (and so no torch): a command's summary is the first docstring line of its function, read
from the source, and a command whose extra is not installed is listed with the extra to install.
"""

from __future__ import annotations

import ast
import importlib.util
import re
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from importlib import metadata
from pathlib import Path

GROUP = "lightning_trav.commands"

_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*")
_EXTRA = re.compile(r"""extra\s*==\s*["']([^"']+)["']""")


@dataclass(frozen=True)
class Command:
    """One registered command: its name and the entry point that runs it with ``argv``."""

    name: str
    entry: metadata.EntryPoint

    @property
    def extras(self) -> tuple[str, ...]:
        """The extras of the project the command needs (``[train]``, ``[deploy,ros]``)."""
        return tuple(self.entry.extras)

    def missing(self) -> list[str]:
        """The requirements of the command's extras that are not installed (empty: it can run)."""
        dist = self.entry.dist
        if dist is None:
            return []
        return [req for extra in self.extras for req in _missing_of(dist.name, extra)]

    def install_hint(self) -> str:
        """What to install for the command: its distribution with the extras, ``lightning_trav[deploy]``."""
        dist = self.entry.dist.name if self.entry.dist is not None else "the project"
        return f"install {dist}[{','.join(self.extras)}]"

    def summary(self) -> str:
        """First line of the command function's docstring, read without importing it."""
        source = _source_file(self.entry.module)
        if source is None:
            return f"(not installed: no module {self.entry.module})"
        tree = ast.parse(source.read_text(encoding="utf-8"), filename=str(source))
        doc = next((ast.get_docstring(node) for node in tree.body
                    if isinstance(node, ast.FunctionDef) and node.name == self.entry.attr), None)
        doc = doc or ast.get_docstring(tree) or ""
        return doc.strip().splitlines()[0] if doc.strip() else ""

    def load(self) -> Callable[[list[str]], int | None]:
        """The command's function (imports its module)."""
        return self.entry.load()


def commands() -> dict[str, Command]:
    """Every registered command by name, sorted (installers do not keep pyproject.toml's order)."""
    return {ep.name: Command(ep.name, ep) for ep in sorted(metadata.entry_points(group=GROUP), key=lambda e: e.name)}


@lru_cache(maxsize=None)
def _missing_of(dist_name: str, extra: str) -> tuple[str, ...]:
    """The requirements of ``extra`` of the distribution ``dist_name`` that are not installed."""
    out = []
    for req in metadata.requires(dist_name) or []:
        marker = _EXTRA.search(req)
        if marker is None or marker.group(1) != extra:
            continue
        name = _NAME.match(req.strip())
        try:
            metadata.distribution(name.group(0))
        except metadata.PackageNotFoundError:
            out.append(name.group(0))
    return tuple(out)


def _source_file(module: str) -> Path | None:
    """The source of ``module`` found from its top-level package's folders, importing nothing.

    ``importlib.util.find_spec`` of a submodule would import its parent packages.
    """
    top, *rest = module.split(".")
    spec = importlib.util.find_spec(top)
    if spec is None:
        return None
    if not rest:
        return Path(spec.origin) if spec.origin else None
    for base in spec.submodule_search_locations or []:
        stem = Path(base, *rest)
        for path in (stem.with_name(stem.name + ".py"), stem / "__init__.py"):
            if path.is_file():
                return path
    return None
