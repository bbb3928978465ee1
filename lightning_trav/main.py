"""``lightning-trav <command>`` (or ``python -m lightning_trav <command>``): the project's one command line.

The commands (synth, prepare, fit, validate, test, predict, benchmark, calibrate, export, onboard, replan,
ros2) are entry points registered in pyproject.toml and found by ``lightning_trav.cli.registry``;
``--help`` lists them without importing any. Every command runs inside the one error boundary,
``lightning_trav.cli_errors.run_cli``: bad input prints ``error: <file>: <problem>`` and exits 2,
a bug prints its traceback and exits 1.
"""

from __future__ import annotations

import sys

from lightning_trav import InputError, __version__
from lightning_trav.cli.lightning import check_ckpt_path
from lightning_trav.cli.registry import Command, commands
from lightning_trav.cli_errors import run_cli

__all__ = ["check_ckpt_path", "help_text", "main"]

USAGE = "usage: lightning-trav <command> [options]   (or: python -m lightning_trav <command> [options])"


def help_text(cmds: dict[str, Command]) -> str:
    """The top-level help: every command with its one-line summary, or why it cannot run here."""
    width = max((len(name) for name in cmds), default=0) + 2
    lines = [USAGE, "", "commands:"]
    for name, cmd in cmds.items():
        missing = cmd.missing()
        note = f"  [unavailable, needs {', '.join(missing)}: {cmd.install_hint()}]" if missing else ""
        lines.append(f"  {name:<{width}}{cmd.summary()}{note}")
    if not cmds:
        lines.append("  none registered: reinstall the project (pip install -e .)")
    lines += ["", "`lightning-trav <command> --help` shows the options of a command."]
    return "\n".join(lines)


def _run(argv: list[str]) -> int:
    cmds = commands()
    if not argv or argv[0] in ("-h", "--help"):
        print(help_text(cmds), file=sys.stdout if argv else sys.stderr)
        return 0 if argv else 2
    if argv[0] == "--version":
        print(f"lightning_trav {__version__}")
        return 0
    if not cmds:  # an install older than the entry points, or none (a bare checkout on PYTHONPATH)
        raise InputError("lightning_trav: no commands registered; reinstall the project (pip install -e .)")
    cmd = cmds.get(argv[0])
    if cmd is None:
        raise InputError(f"{argv[0]}: not a command (`lightning-trav --help` lists them)")
    try:
        entry = cmd.load()
    except ModuleNotFoundError as exc:
        if not cmd.missing():
            raise  # the command's requirements are installed: a bug, not a missing extra
        raise InputError(f"{cmd.name}: needs {', '.join(cmd.missing())} ({cmd.install_hint()})") from exc
    return int(entry(argv[1:]) or 0)


def main(args: list[str] | None = None) -> int:
    """Run one command: its exit status (2 with ``error: ...`` on bad input; a bug raises)."""
    argv = list(sys.argv[1:] if args is None else args)
    return run_cli(lambda: _run(argv))
