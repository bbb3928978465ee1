"""Endpoints on impassable terrain: the nearest traversable cell within a radius (no torch)."""

from __future__ import annotations

import math

import numpy as np

from lightning_trav import InputError
from lightning_trav.planning.errors import EndpointOccupied
from lightning_trav.planning.settings import DEFAULTS


def snap_to_traversable(
    cost: np.ndarray, cell: tuple[int, int], radius: float, lethal: float = DEFAULTS.lethal, *, name: str = "costmap"
) -> tuple[int, int]:
    """Nearest traversable cell (Euclidean, in cells) within ``radius`` of ``cell``.

    Raises ``InputError`` naming ``name`` when ``cell`` is off the grid or nothing traversable
    lies within ``radius``. Ties go to the smallest (row, col).
    """
    c = np.asarray(cost)
    h, wd = c.shape
    r0, c0 = int(cell[0]), int(cell[1])
    if not (0 <= r0 < h and 0 <= c0 < wd):
        raise InputError(f"{name}: cell ({r0}, {c0}) is outside the {h}x{wd} grid")
    v = c[r0, c0]
    if v < lethal:
        return r0, c0
    k = math.floor(radius)
    ra, rb = max(0, r0 - k), min(h, r0 + k + 1)
    ca, cb = max(0, c0 - k), min(wd, c0 + k + 1)
    win = c[ra:rb, ca:cb]
    rr, cc = np.mgrid[ra:rb, ca:cb]
    d2 = (rr - r0) ** 2 + (cc - c0) ** 2
    ok = (win < lethal) & (d2 <= radius * radius)
    if not ok.any():
        raise EndpointOccupied(f"{name}: no traversable cell within {radius:g} cells of ({r0}, {c0})")
    d2 = np.where(ok, d2, np.iinfo(np.int64).max)
    i = int(np.argmin(d2))  # row-major argmin: ties resolve to the smallest (row, col)
    return int(rr.flat[i]), int(cc.flat[i])
