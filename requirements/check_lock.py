"""Fail when the running venv holds a distribution the lock does not pin, or pins otherwise.

``pip install -c LOCK`` only constrains what the lock names: a dependency added to pyproject.toml
without ``make lock`` would install at whatever version is newest that day, unseen. This check,
run right after the install, turns that into an error naming the package.
Usage: ``python requirements/check_lock.py LOCK [IGNORED_NAME ...]``.
"""

from __future__ import annotations

import re
import sys
from importlib import metadata


def canonical(name: str) -> str:
    """PEP 503 normalised name (``Foo_bar`` -> ``foo-bar``)."""
    return re.sub(r"[-_.]+", "-", name).lower()


def read_lock(path: str) -> dict[str, str]:
    """``{name: version}`` of the ``name==version`` lines of a pip-compile output."""
    pins = {}
    for line in open(path, encoding="utf-8"):
        m = re.match(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s;\\]+)", line)
        if m:
            pins[canonical(m.group(1))] = m.group(2)
    return pins


def main(argv: list[str]) -> int:
    """Compare the installed distributions with the lock; print each mismatch; 0 when none."""
    lock, ignored = argv[0], {canonical(n) for n in argv[1:]} | {"pip"}
    pins = read_lock(lock)
    bad = []
    for dist in metadata.distributions():
        # Egg-info records inside the ROS wheels (rclpy, std_msgs, ...) are files of a locked wheel,
        # not distributions pip installed; only .dist-info ones are pip's.
        if not str(getattr(dist, "_path", "")).endswith(".dist-info"):
            continue
        name = canonical(dist.metadata["Name"])
        if name in ignored:
            continue
        if name not in pins:
            bad.append(f"{name}=={dist.version} is installed but not in the lock")
        elif pins[name] != dist.version:
            bad.append(f"{name}=={dist.version} is installed, the lock pins {pins[name]}")
    for b in bad:
        print(f"error: {lock}: {b} (run `make lock`)", file=sys.stderr)
    return 2 if bad else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
