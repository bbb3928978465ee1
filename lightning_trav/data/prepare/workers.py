"""Child processes for `prepare --workers N`: one process per scene, at most N at once.

A process per scene (rather than a pool) ties every failure to its scene: a worker killed by
the out-of-memory killer is reported for the scene it was building while the other scenes go
on, where a ``ProcessPoolExecutor`` breaks as a whole (``BrokenProcessPool`` for every pending
scene). Workers die with the run: each watches the run's sentinel pipe (and asks for
``PR_SET_PDEATHSIG``), and an interrupted or terminated run terminates its workers before it
returns, so no orphan keeps writing scenes after ``kill`` of the main process.
"""

from __future__ import annotations

import contextlib
import ctypes
import multiprocessing
import os
import signal
import sys
import tempfile
import threading
import traceback
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from multiprocessing.connection import wait
from pathlib import Path
from typing import Any

from lightning_trav import InputError
from lightning_trav.cli_errors import user_error
from lightning_trav.output_dirs import remove_stale_partials, scratch_dir

_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


@dataclass
class Outcome:
    """How one job ended: a value, a user error (one line), or a bug (traceback text)."""

    key: str
    value: Any = None
    error: str | None = None
    bug: str | None = None


def arm_parent_death_signal() -> None:
    """Linux: the kernel sends this process SIGKILL when its parent dies (no-op elsewhere)."""
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)


def die_with_parent() -> None:
    """Kill this worker as soon as the run that started it dies.

    Under the forkserver a worker's parent is the fork server, which would outlive the run while
    any worker holds its "alive" pipe; so the server itself is tethered to the run (it imports
    ``lightning_trav.data.prepare.forkserver_tether``) and dies with it, and the kernel then kills the
    worker. A daemon thread waiting on the run's sentinel covers systems without the signal.
    """
    arm_parent_death_signal()
    parent = multiprocessing.parent_process()
    if parent is None or parent.sentinel is None:
        return

    def watch() -> None:
        wait([parent.sentinel])
        os.kill(os.getpid(), signal.SIGKILL)

    threading.Thread(target=watch, name="watch-run", daemon=True).start()


def _child(conn, fn: Callable, args: tuple, init: Callable | None, initargs: tuple) -> None:
    die_with_parent()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C: the parent terminates its workers
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    try:
        if init is not None:
            init(*initargs)
        reply = ("ok", fn(*args))
    except InputError as exc:
        reply = ("error", str(exc))
    except Exception as exc:  # noqa: BLE001 - isolated per scene, reported with its traceback
        msg = user_error(exc)
        reply = ("error", msg) if msg is not None else ("bug", traceback.format_exc())
    conn.send(reply)
    conn.close()


def _death(exitcode: int | None) -> str:
    if exitcode is not None and exitcode < 0:
        try:
            name = signal.Signals(-exitcode).name
        except ValueError:
            name = f"signal {-exitcode}"
        hint = " (e.g. by the out-of-memory killer)" if -exitcode == signal.SIGKILL else ""
        return f"worker process killed by {name}{hint}"
    return f"worker process exited with status {exitcode} without a result"


def _stop(procs: list) -> None:
    for p in procs:
        if p.is_alive():
            p.terminate()
    for p in procs:
        p.join(5)
        if p.is_alive():
            p.kill()
            p.join()


def run_jobs(jobs: list[tuple[str, tuple]], fn: Callable, workers: int, ctx, *, init: Callable | None = None,
             initargs: tuple = ()) -> Iterator[Outcome]:
    """Run ``fn(*args)`` for each ``(key, args)`` in its own process, ``workers`` at a time; yields outcomes."""
    pending = list(reversed(jobs))
    running: dict[Any, tuple[str, Any]] = {}  # read end of the result pipe -> (key, process)
    with run_temp_dir():  # the fork server's socket: in a folder a killed run's successor removes
        try:
            while pending or running:
                while pending and len(running) < max(1, workers):
                    key, args = pending.pop()
                    r, w = ctx.Pipe(duplex=False)
                    p = ctx.Process(target=_child, args=(w, fn, args, init, initargs), daemon=True,
                                    name=f"prepare-{key}")
                    p.start()
                    w.close()
                    running[r] = (key, p)
                for conn in wait(list(running)):
                    key, p = running.pop(conn)
                    try:
                        status, payload = conn.recv()
                    except (EOFError, OSError):
                        status, payload = "died", None
                    conn.close()
                    p.join()
                    if status == "ok":
                        yield Outcome(key, value=payload)
                    elif status == "error":
                        yield Outcome(key, error=payload)
                    elif status == "bug":
                        yield Outcome(key, bug=payload)
                    else:
                        yield Outcome(key, error=f"{key}: {_death(p.exitcode)}; rerun to retry this scene")
        finally:
            _stop([p for _, p in running.values()])
            for conn in running:
                conn.close()


MP_TEMP = "lt-mp"  # a run's multiprocessing temp folder: TMP/.lt-mp.partial-<pid>-<rand> (short: a socket lives there)
_MAX_SOCKET_DIR = 107 - len("/listener-12345678") - len(f".{MP_TEMP}.partial-4194304-12345678") - 1  # AF_UNIX: 108


@contextlib.contextmanager
def run_temp_dir() -> Iterator[Path]:
    """Point multiprocessing's temp folder (the fork server's socket) at one the run owns, removed after.

    multiprocessing's own ``pymp-*`` folder goes only at a normal exit, so every killed run would
    leave one in the system temp folder; this one is locked while the run lives
    (``output_dirs.scratch_dir``) and the next run removes those of dead runs.
    """
    from multiprocessing import forkserver, process

    root = Path(tempfile.gettempdir())
    remove_stale_partials(root, MP_TEMP)
    config = process.current_process()._config
    if config.get("tempdir") is not None or len(str(root)) > _MAX_SOCKET_DIR:
        # this process made one already (in-process callers), or the socket path would be too long
        yield Path(config.get("tempdir") or root)
        return
    with scratch_dir(root, MP_TEMP) as tmp:
        config["tempdir"] = str(tmp)
        try:
            yield tmp
        finally:
            server = forkserver._forkserver
            if str(getattr(server, "_forkserver_address", None) or "").startswith(str(tmp)):
                server._stop()  # its socket is in tmp: a later run in this process starts its own
            config.pop("tempdir", None)


@contextlib.contextmanager
def terminate_on_sigterm() -> Iterator[None]:
    """SIGTERM raises SystemExit(143) in the main thread, so cleanup (workers, staging) runs."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def _raise(signum, frame):
        raise SystemExit(128 + signum)

    old = signal.signal(signal.SIGTERM, _raise)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)
