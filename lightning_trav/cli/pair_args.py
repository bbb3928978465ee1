"""Pair-valued options (``--goal LAT,LON``, ``--start-utm E,N``): the argv pre-pass and the parser (no torch).

argparse reads a token starting with '-' as an option unless it looks like one negative number,
so ``--goal -33.8,151.2`` (southern latitude) fails with "expected one argument".
:func:`join_pair_values` rewrites such a pair option and its value as ``--goal=-33.8,151.2``
before argparse sees them; :func:`parse_pair` turns the value into two floats or raises the
one-line ``InputError``.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from lightning_trav import InputError


def join_pair_values(argv: Sequence[str], options: Iterable[str]) -> list[str]:
    """``argv`` with every ``OPT VALUE`` of a pair option in ``options`` whose VALUE starts with '-' as ``OPT=VALUE``.

    The value is the next token unless that is a long option (``--goal --out DIR`` stays
    argparse's "expected one argument"); a value typed with a space after its comma
    (``--goal -33.8, 151.2``) is joined with the token after it. ``OPT=VALUE`` and the tokens
    after ``--`` are left as they are. Options must be given in full (not abbreviated).
    """
    opts = set(options)
    argv = list(argv)
    out, i = [], 0
    while i < len(argv):
        tok = argv[i]
        if tok == "--":
            out.extend(argv[i:])
            break
        nxt = argv[i + 1] if i + 1 < len(argv) else None
        if tok in opts and nxt is not None and not nxt.startswith("--") and (nxt.startswith("-") or nxt.endswith(",")):
            value, i = nxt, i + 2
            if value.endswith(",") and i < len(argv) and not argv[i].startswith("--"):
                value, i = value + argv[i], i + 1
            out.append(f"{tok}={value}")
            continue
        out.append(tok)
        i += 1
    return out


def parse_pair(text: str, what: str) -> tuple[float, float]:
    """'A,B' -> (A, B) floats; InputError naming the option otherwise."""
    try:
        a, b = (float(v) for v in text.split(","))
    except ValueError:
        raise InputError(f"{what}: expected two comma-separated numbers, got {text!r}") from None
    if not (np.isfinite(a) and np.isfinite(b)):
        raise InputError(f"{what}: non-finite coordinates {text!r}")
    return a, b
