"""Output folders written safely (no torch): one writer per folder, staged folders, safe joins.

* :func:`folder_lock`: an exclusive ``flock`` on a lock file; a second run into the same folder
  gets a one-line ``InputError`` (exit 2). The kernel drops the lock when its owner dies, so a
  killed run never leaves a lock held; a run that ends removes the file.
* :func:`staged_dir`: a hidden ``.<name>.partial-<pid>-<rand>`` folder beside the target, renamed
  into place as a whole on success. Its owner holds a ``flock`` on ``<partial>.lock`` while it
  writes, so :func:`remove_stale_partials` removes only folders whose owner is gone (a folder
  another live process is still writing is left alone).
* :func:`safe_component` / :func:`safe_join`: names read from files (scene ids, index paths)
  joined into a path must be one plain file-name component, so they cannot leave the root.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import secrets
import shutil
import time
from collections.abc import Iterator
from pathlib import Path

from lightning_trav import InputError

LOCK_NAME = ".lightning_trav.lock"
PARTIAL = ".partial-"
_MAX_NAME_BYTES = 200  # leaves room for the ".<name>.partial-..." staging names (255-byte limit)


def safe_component(name: object, what: str = "scene id") -> str:
    """``name`` if it is one plain path component (no separator, not '.'/'..', no leading '.')."""
    if not isinstance(name, str) or not name:
        raise InputError(f"{what} {name!r}: must be a non-empty string")
    bad = (name in (".", "..") or "/" in name or "\\" in name or "\0" in name or name.startswith(".")
           or name != name.strip() or len(name.encode("utf-8", "surrogateescape")) > _MAX_NAME_BYTES)
    if bad:
        raise InputError(f"{what} {name!r}: must be a single file-name component (no '/', '..', "
                         f"leading '.', surrounding spaces; at most {_MAX_NAME_BYTES} bytes)")
    return name


def safe_join(root: str | Path, name: object, what: str = "scene id") -> Path:
    """``root / name`` for a validated single component: the result is always inside ``root``."""
    return Path(root) / safe_component(name, what)


def _try_flock(fd: int) -> bool:
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    return True


def _is_file_of(fd: int, path: Path) -> bool:
    """Whether ``path`` still names the file open as ``fd`` (a lock file a finished run removed does not)."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return False
    mine = os.fstat(fd)
    return (st.st_dev, st.st_ino) == (mine.st_dev, mine.st_ino)


@contextlib.contextmanager
def folder_lock(lock_path: str | Path, folder: str | Path, what: str, wait_s: float = 0.0) -> Iterator[None]:
    """Hold an exclusive lock for writing ``folder``; InputError if another run holds it after ``wait_s``.

    The lock file is removed when the run ends (the holder unlinks it while still locked; a
    waiter that then gets the lock of the unlinked file sees that its path is gone and opens
    it afresh). A killed run leaves the file, but the kernel has dropped its lock.
    """
    lock_path = Path(lock_path)
    lock_path.parent.mkdir(parents=True, exist_ok=True)
    deadline = time.monotonic() + wait_s
    while True:
        fd = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o644)
        if _try_flock(fd):
            if _is_file_of(fd, lock_path):
                break
            os.close(fd)  # locked a file its holder removed meanwhile: take the current one
            continue
        if time.monotonic() >= deadline:
            owner = os.pread(fd, 64, 0).decode(errors="replace").strip()
            os.close(fd)
            who = f" (pid {owner})" if owner.isdigit() else ""
            raise InputError(f"{folder}: another {what} run{who} is writing into this folder; wait for it "
                             f"to finish or choose another output folder")
        os.close(fd)
        time.sleep(0.1)
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield
    finally:
        if _is_file_of(fd, lock_path):
            with contextlib.suppress(OSError):
                os.unlink(lock_path)  # still locked: whoever opens the name next creates a new file
        os.close(fd)


def _owned_lock(path: Path) -> int:
    """Create and lock ``path`` (a fresh name); the descriptor holds the lock until closed."""
    fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644)
    fcntl.flock(fd, fcntl.LOCK_EX)
    if os.fstat(fd).st_ino != os.stat(path).st_ino:  # a cleaner removed it between create and lock
        os.close(fd)
        raise InputError(f"{path}: staging lock removed while being taken; rerun")
    return fd


def _rmtree(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        with contextlib.suppress(FileNotFoundError):
            path.unlink()


def replace_dir(src: Path, final: Path, aside: Path) -> None:
    """Move folder ``src`` onto ``final``; a previous ``final`` is first renamed to ``aside``, then removed."""
    moved = False
    if final.exists() or final.is_symlink():
        os.replace(final, aside)
        moved = True
    os.replace(src, final)
    if moved:
        _rmtree(aside)


@contextlib.contextmanager
def _locked_partial(parent: Path, name: str) -> Iterator[Path]:
    """``parent/.<name>.partial-<pid>-<rand>`` (not created), locked while in use; removed with its lock after.

    The lock (``<that>.lock``) tells ``remove_stale_partials`` a live run's folder from a killed one's.
    It is taken inside the ``try``, so a signal between its creation and the folder still removes it.
    """
    base = parent / f".{name}{PARTIAL}{os.getpid()}-{secrets.token_hex(4)}"
    lock = base.with_name(base.name + ".lock")
    fd = None
    try:
        fd = _owned_lock(lock)
        yield base
    finally:
        _rmtree(base)
        with contextlib.suppress(FileNotFoundError):
            lock.unlink()  # our pid and a random token: no other run's lock has this name
        if fd is not None:
            os.close(fd)


@contextlib.contextmanager
def staged_dir(final: str | Path, create: bool = True) -> Iterator[Path]:
    """A hidden staging folder beside ``final``; on success it replaces ``final`` as a whole.

    On any exception the staging folder is removed and ``final`` is left as it was.
    ``create=False`` leaves creating the folder to the caller (the path does not exist yet).
    """
    final = Path(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    with _locked_partial(final.parent, final.name) as base:
        if create:
            base.mkdir()
        yield base
        replace_dir(base, final, base.with_name(base.name + ".old"))


@contextlib.contextmanager
def scratch_dir(parent: str | Path, name: str) -> Iterator[Path]:
    """A fresh private ``.<name>.partial-<pid>-<rand>`` folder in ``parent``, removed with its contents after.

    Locked like a staging folder while in use, so ``remove_stale_partials(parent, name)`` removes
    the ones whose owner was killed (SIGKILL runs no cleanup) and keeps those of live runs.
    """
    with _locked_partial(Path(parent), name) as base:
        base.mkdir(mode=0o700)
        yield base


def check_replaceable(folder: str | Path, marker: str) -> None:
    """InputError unless ``folder`` is absent, empty, or a former result (holds ``marker``).

    A staged result replaces the folder as a whole, which must never delete unrelated files.
    """
    folder = Path(folder)
    if not folder.exists():
        return
    if not folder.is_dir():
        raise InputError(f"{folder}: exists and is not a folder")
    names = sorted(p.name for p in folder.iterdir())
    if names and marker not in names:
        shown = ", ".join(names[:3]) + (", ..." if len(names) > 3 else "")
        raise InputError(f"{folder}: not empty and not a previous result (no {marker}; holds {shown}); "
                         f"choose a new or empty output folder")


def remove_stale_partials(root: str | Path, name: str | None = None) -> list[Path]:
    """Remove the staging leftovers in ``root`` whose owner is gone; the removed paths.

    Leftovers are ``.*.partial-*`` folders (of ``name`` only, if given).
    """
    root = Path(root)
    removed = []
    prefix = f".{name}{PARTIAL}" if name is not None else "."
    entries = sorted((p for p in root.iterdir() if p.name.startswith(prefix) and PARTIAL in p.name),
                     key=lambda p: p.name.endswith(".lock"))  # lock files last: they guard the folders
    for p in entries:
        base = p.name.removesuffix(".lock").removesuffix(".old")
        lock = root / f"{base}.lock"
        try:
            fd = os.open(lock, os.O_RDWR)
        except FileNotFoundError:
            fd = None  # an owner creates its lock before its folder: no lock, no owner
        except PermissionError:
            continue  # another user's (a shared temp folder): not ours to judge
        try:
            if fd is not None and not _try_flock(fd):
                continue  # a live process is writing it
            _rmtree(p)
            removed.append(p)
        finally:
            if fd is not None:
                os.close(fd)
    return removed
