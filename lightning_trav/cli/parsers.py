"""The one way a command builds its argument parser: ``lightning-trav <command>`` and its defaults in ``--help``.

Torch-free (argparse only): ``deploy/`` and ``export/`` build their parsers with it too.
"""

from __future__ import annotations

import argparse
import copy

PROG = "lightning-trav"


def command_prog(command: str) -> str:
    """The program name a command's ``--help`` and errors show: ``lightning-trav <command>``."""
    return f"{PROG} {command}"


def states_default(action: argparse.Action) -> bool:
    """True for an option whose default is worth a ``(default: X)`` in ``--help``.

    Flags (store_true / store_false), ``None``, empty and suppressed defaults are not: "(default:
    None)" tells a reader less than the help text does.
    """
    d = action.default
    return bool(action.option_strings or action.nargs in (argparse.OPTIONAL, argparse.ZERO_OR_MORE)) and not (
        d is None or d is argparse.SUPPRESS or isinstance(d, bool) or (isinstance(d, (list, tuple, str)) and not d)
        or action.help is argparse.SUPPRESS
    )


class DefaultsHelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Appends ``(default: X)`` to an option's help unless the help already states its default."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if "default" in text.lower() or not states_default(action):
            return text
        return f"{text} (default: %(default)s)" if text else "(default: %(default)s)"

    def _format_action(self, action: argparse.Action) -> str:
        if not action.help and states_default(action):  # argparse prints nothing after an option without help
            action = copy.copy(action)
            action.help = "(default: %(default)s)"
        return super()._format_action(action)


def command_parser(command: str, description: str | None = None, **kwargs) -> argparse.ArgumentParser:
    """An ``ArgumentParser`` for ``lightning-trav <command>`` whose ``--help`` shows every default.

    Args:
        command: the command's registered name (pyproject.toml's ``lightning_trav.commands``).
        description: the text under the usage line.
        **kwargs: further ``argparse.ArgumentParser`` arguments.
    """
    kwargs.setdefault("formatter_class", DefaultsHelpFormatter)
    return argparse.ArgumentParser(prog=command_prog(command), description=description, **kwargs)
