"""Every command's ``--help`` names ``lightning-trav <command>`` and shows the defaults of its options."""

from __future__ import annotations

import argparse

import pytest
import tomllib

from lightning_trav.cli.parsers import DefaultsHelpFormatter, command_parser, states_default
from lightning_trav.cli.registry import GROUP, commands
from lightning_trav.main import main
from tests.helpers.installed import ROOT, write_install

# The commands pyproject.toml registers, read at collection time so each gets a test of its own.
ENTRY_POINTS = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["entry-points"][GROUP]
REGISTERED = sorted(ENTRY_POINTS)
# LightningCLI's commands: jsonargparse's own formatter shows every default; the others use command_parser.
LIGHTNING = {name for name, target in ENTRY_POINTS.items() if target.startswith("lightning_trav.cli.lightning:")}


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory):
    """The checkout's commands as pyproject.toml declares them now (tests/helpers/installed.py)."""
    return write_install(tmp_path_factory.mktemp("site"))


@pytest.fixture
def registered(installed, monkeypatch: pytest.MonkeyPatch):
    """``installed`` first on sys.path: importlib.metadata reads its commands in this process."""
    monkeypatch.syspath_prepend(str(installed))
    return installed


def shows_default(action: argparse.Action) -> bool:
    """True for an option whose default ``--help`` must state (jsonargparse's hidden ``--x:discard`` aside)."""
    return bool(action.option_strings) and states_default(action) and not any(":" in s for s in action.option_strings)


def option_blocks(help_text: str) -> dict[str, str]:
    """Option string -> its invocation line and help lines, from formatted ``--help`` output."""
    blocks: dict[str, list[str]] = {}
    current: list[str] = []
    for line in help_text.splitlines():
        if line.startswith("  -"):  # an option's invocation line
            current = [line]
            for part in line.strip().split(", "):
                blocks[part.split()[0]] = current
        elif current and line.startswith("   "):
            current.append(line)
        else:
            current = []
    return {k: " ".join(v) for k, v in blocks.items()}


@pytest.fixture
def help_of(registered, capsys, monkeypatch):
    """``main([cmd, '--help'])`` -> (stdout, the parser that printed it)."""
    printed: list[argparse.ArgumentParser] = []
    real = argparse.ArgumentParser.format_help

    def record(self: argparse.ArgumentParser) -> str:
        printed.append(self)
        return real(self)

    monkeypatch.setattr(argparse.ArgumentParser, "format_help", record)

    def run(cmd: str) -> tuple[str, argparse.ArgumentParser]:
        with pytest.raises(SystemExit) as exc:
            main([cmd, "--help"])
        assert exc.value.code == 0
        return capsys.readouterr().out, printed[-1]

    return run


def test_every_registered_command_is_checked(registered) -> None:
    assert sorted(commands()) == REGISTERED and len(REGISTERED) >= 11


@pytest.mark.parametrize("cmd", REGISTERED)
def test_help_names_the_command_and_shows_defaults(cmd: str, help_of) -> None:
    out, parser = help_of(cmd)
    # LightningCLI's subcommands print "lightning-trav [options] fit" (the main parser's options come first)
    usage = out.splitlines()[0].replace(" [options]", "")
    assert usage.startswith(f"usage: lightning-trav {cmd} ") or usage == f"usage: lightning-trav {cmd}", usage
    blocks = option_blocks(out)
    missing = [a.option_strings[-1] for a in parser._actions
               if shows_default(a) and "default" not in blocks.get(a.option_strings[-1], "").lower()]
    assert missing == [], f"{cmd}: options whose --help does not show their default: {missing}"
    assert cmd in LIGHTNING or parser.formatter_class is DefaultsHelpFormatter


def test_the_formatter_adds_a_default_once() -> None:
    p = command_parser("demo", description="x")
    p.add_argument("--k", type=int, default=4, help="routes")
    p.add_argument("--stated", type=int, default=3, help="already said (default 3)")
    p.add_argument("--flag", action="store_true", help="a flag")
    p.add_argument("--none", default=None, help="unset")
    p.add_argument("--bare", default="x")
    text = p.format_help()
    assert p.prog == "lightning-trav demo" and p.formatter_class is DefaultsHelpFormatter
    blocks = option_blocks(text)
    assert "(default: 4)" in blocks["--k"]
    assert blocks["--stated"].count("default") == 1
    assert "default" not in blocks["--flag"] and "default" not in blocks["--none"]
    assert "(default: x)" in blocks["--bare"]  # argparse alone prints nothing for an option without help
