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
    after ``--`` are left as they are. An abbreviation (``--map-o``: a prefix of a pair option, as
    argparse accepts) is joined too and keeps its spelling, so argparse still resolves it or
    reports it ambiguous (``--go``: ``--goal`` or ``--goal-utm``) exactly as without the pre-pass.
    """
    opts = tuple(options)
    argv = list(argv)
    out, i = [], 0
    while i < len(argv):
        tok = argv[i]
        if tok == "--":
            out.extend(argv[i:])
            break
        nxt = argv[i + 1] if i + 1 < len(argv) else None
        is_value = nxt is not None and not nxt.startswith("--") and (nxt.startswith("-") or nxt.endswith(","))
        if is_value and _names_pair_option(tok, opts):
            value, i = nxt, i + 2
            if value.endswith(",") and i < len(argv) and not argv[i].startswith("--"):
                value, i = value + argv[i], i + 1
            out.append(f"{tok}={value}")
            continue
        out.append(tok)
        i += 1
    return out


def _names_pair_option(tok: str, opts: tuple[str, ...]) -> bool:
    """``tok`` is one of ``opts`` or a long-option abbreviation of one (argparse's allow_abbrev)."""
    if tok in opts:
        return True
    return tok.startswith("--") and len(tok) > 2 and "=" not in tok and any(o.startswith(tok) for o in opts)


def parse_pair(text: str, what: str) -> tuple[float, float]:
    """'A,B' -> (A, B) floats; InputError naming the option otherwise."""
    try:
        a, b = (float(v) for v in text.split(","))
    except ValueError:
        raise InputError(f"{what}: expected two comma-separated numbers, got {text!r}") from None
    if not (np.isfinite(a) and np.isfinite(b)):
        raise InputError(f"{what}: non-finite coordinates {text!r}")
    return a, b
