"""One command line: ``lightning-trav --help`` lists every command without importing torch, and dispatches."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from lightning_trav.main import main
from tests.helpers.installed import ROOT, write_install

COMMANDS = ("synth", "prepare", "fit", "validate", "test", "predict", "benchmark", "calibrate", "export", "onboard",
            "replan", "ros2")
HEAVY = ("torch", "torchvision", "lightning", "numpy", "rasterio", "onnxruntime")


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The checkout's metadata as pyproject.toml declares it now (see tests/helpers/installed.py)."""
    return write_install(tmp_path_factory.mktemp("site"))


@pytest.fixture
def registered(installed: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """``installed`` first on sys.path, so importlib.metadata reads its commands in this process."""
    monkeypatch.syspath_prepend(str(installed))
    return installed


def _listed(help_text: str) -> dict[str, str]:
    """Command -> summary from the ``commands:`` section of the top-level help."""
    section = help_text.split("commands:\n", 1)[1].split("\n\n", 1)[0]
    return {line.split()[0]: line.split(None, 1)[1] for line in section.splitlines() if line.strip()}


def test_help_lists_every_command_and_imports_no_torch(installed: Path) -> None:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(installed), str(ROOT)])}
    proc = subprocess.run([sys.executable, "-X", "importtime", "-m", "lightning_trav", "--help"], cwd=installed,
                          env=env, capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    listed = _listed(proc.stdout)
    assert list(listed) == sorted(COMMANDS)
    assert all(summary and not summary.startswith("(not installed") for summary in listed.values()), listed
    imported = {line.split("|")[-1].strip().split(".")[0] for line in proc.stderr.splitlines()
                if line.startswith("import time:")}
    assert "lightning_trav" in imported and not imported & set(HEAVY), sorted(imported & set(HEAVY))


@pytest.mark.parametrize("name", ["synth", "prepare", "benchmark", "calibrate", "export", "onboard", "replan"])
def test_each_command_runs_its_own_parser(name: str, registered: Path, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main([name, "--help"])
    assert exc.value.code == 0
    assert "usage:" in capsys.readouterr().out


def test_no_command_or_an_unknown_one_is_a_usage_error(registered: Path, capsys) -> None:
    assert main([]) == 2
    assert "commands:" in capsys.readouterr().err
    assert main(["fitt", "--config", "x.yaml"]) == 2
    assert capsys.readouterr().err.strip() == "error: fitt: not a command (`lightning-trav --help` lists them)"


def test_a_command_whose_extra_is_missing(registered: Path, tmp_path: Path, monkeypatch, capsys) -> None:
    # a plugin of another distribution whose extra names a package that is not installed
    info = tmp_path / "lt_plugin-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: lt_plugin\nVersion: 1.0\nProvides-Extra: gpu\n"
                                   'Requires-Dist: lt-absent-package>=1; extra == "gpu"\n')
    (info / "entry_points.txt").write_text("[lightning_trav.commands]\nghost = lt_ghost_module:cli [gpu]\n")
    (tmp_path / "lt_ghost_module.py").write_text('import lt_absent_package\n\n\ndef cli(argv):\n    """Haunt."""\n')
    monkeypatch.syspath_prepend(str(tmp_path))
    assert main(["--help"]) == 0
    line = next(s for s in capsys.readouterr().out.splitlines() if s.strip().startswith("ghost"))
    assert "Haunt. " in line and "[unavailable, needs lt-absent-package: install lt_plugin[gpu]]" in line
    assert main(["ghost"]) == 2
    assert capsys.readouterr().err.strip() == "error: ghost: needs lt-absent-package (install lt_plugin[gpu])"


def test_a_bug_in_a_command_is_not_a_user_error(registered: Path, tmp_path: Path, monkeypatch) -> None:
    info = tmp_path / "lt_buggy-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: lt_buggy\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text("[lightning_trav.commands]\nbuggy = lt_buggy_module:cli\n")
    (tmp_path / "lt_buggy_module.py").write_text("import lt_not_a_module_anyone_declared\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(ModuleNotFoundError):
        main(["buggy"])


def test_an_install_without_commands_says_to_reinstall(monkeypatch, capsys) -> None:
    monkeypatch.setattr("lightning_trav.main.commands", dict)
    assert main(["fit"]) == 2
    assert "no commands registered; reinstall the project" in capsys.readouterr().err
