"""The one error boundary of every command line (no torch).

Errors a user can cause (``InputError``; OS errors such as a missing file, a read-only or full
disk; unreadable rasters; memory exhausted by an input) print ``error: <file>: <problem>`` and
exit 2. Anything else is a bug: its traceback is printed and the exit status is 1. A closed
stdout (``cmd | head``) ends the command quietly; Ctrl-C (SIGINT) exits 130 quietly.
"""

from __future__ import annotations

import errno
import os
import sys
from collections.abc import Callable

from lightning_trav import InputError


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def _chain(exc: BaseException | None, follow_context: bool) -> list[BaseException]:
    out, seen = [], set()
    while exc is not None and id(exc) not in seen:
        out.append(exc)
        seen.add(id(exc))
        exc = exc.__cause__ or (exc.__context__ if follow_context else None)
    return out


def _is_raster_error(exc: BaseException) -> bool:
    # rasterio's RasterioError and GDAL's CPLE_* errors: unreadable, truncated or unwritable rasters
    return type(exc).__module__.split(".")[0] == "rasterio"


def user_error(exc: BaseException) -> str | None:
    """The one-line message of an error a user can cause, None for a bug.

    The ``InputError`` may be wrapped (jsonargparse wraps errors raised while it instantiates
    the model or data module in its own ValueError); the other kinds count only where they were
    raised or as the explicit cause.
    """
    for e in _chain(exc, follow_context=True):
        if isinstance(e, InputError):
            return str(e)
    for e in _chain(exc, follow_context=False):
        if isinstance(e, BrokenPipeError):
            return None
        if isinstance(e, OSError) and not _is_raster_error(e):
            problem = e.strerror or _first_line(e)
            if e.errno == errno.ENOSPC:
                problem += " (the disk is full)"
            if e.filename is not None:
                extra = f" -> {e.filename2}" if e.filename2 is not None else ""
                return f"{e.filename}{extra}: {problem}"
            return problem
        if _is_raster_error(e):
            return _first_line(e)
        if isinstance(e, MemoryError):
            return f"out of memory ({_first_line(e)}); the input is too large for this machine"
    return None


def _quiet_stdout() -> None:
    """Point stdout at /dev/null so the interpreter's final flush does not raise again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass


def run_cli(fn: Callable[[], int | None]) -> int:
    """Run a command: its status, 2 with ``error: ...`` for user errors, a bug propagates (exit 1)."""
    try:
        return int(fn() or 0)
    except BrokenPipeError:
        _quiet_stdout()
        return 1
    except KeyboardInterrupt:  # Ctrl-C: the user's choice, not a bug (the commands' cleanup has run)
        return 130
    except Exception as exc:
        msg = user_error(exc)
        if msg is None:
            raise
        print(f"error: {msg}", file=sys.stderr)
        return 2
