"""The project's install metadata, written from pyproject.toml into a folder for tests.

``write_install(folder)`` writes ``lightning_trav-<version>.dist-info`` (Requires-Dist with the
extras, entry points) and links each ``package-dir`` name (``lightning_trav_export`` ...) to its
folder, as ``pip install -e .`` would. Put the folder first on ``sys.path`` or ``PYTHONPATH``:
the command tests then read the commands pyproject.toml registers now, not those of an older
install of the checkout.
"""

from __future__ import annotations

from pathlib import Path

import tomllib

ROOT = Path(__file__).resolve().parents[2]


def write_install(folder: Path, root: Path = ROOT) -> Path:
    """Write the dist-info and package links of ``root``'s pyproject.toml into ``folder``."""
    project = tomllib.loads((root / "pyproject.toml").read_text())
    meta, tool = project["project"], project.get("tool", {}).get("setuptools", {})
    info = folder / f"{meta['name']}-{meta['version']}.dist-info"
    info.mkdir(parents=True, exist_ok=True)
    lines = ["Metadata-Version: 2.1", f"Name: {meta['name']}", f"Version: {meta['version']}"]
    lines += [f"Requires-Dist: {req}" for req in meta.get("dependencies", [])]
    for extra, reqs in meta.get("optional-dependencies", {}).items():
        lines.append(f"Provides-Extra: {extra}")
        lines += [f'Requires-Dist: {req}; extra == "{extra}"' for req in reqs]
    (info / "METADATA").write_text("\n".join(lines) + "\n")
    groups = {"console_scripts": meta.get("scripts", {}), **meta.get("entry-points", {})}
    text = "".join(f"[{g}]\n" + "".join(f"{k} = {v}\n" for k, v in eps.items()) + "\n" for g, eps in groups.items())
    (info / "entry_points.txt").write_text(text)
    for name, src in tool.get("package-dir", {}).items():
        link = folder / name
        if name and not link.exists():
            link.symlink_to(root / src, target_is_directory=True)
    return folder
