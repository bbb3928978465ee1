"""Exact discrete Frechet distance (Eiter and Mannila 1994), O(N M) time, O(min(N, M)) memory."""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, nogil=True, error_model="numpy")
def _diagonal(cur, p1, p2, px, py, qx, qy, off, lo, hi):
    """One anti-diagonal of the coupling table (cells independent: the loop vectorises)."""
    for j in range(lo, hi + 1):
        x = px[off + j] - qx[j]
        y = py[off + j] - qy[j]
        e = x * x + y * y
        up = p1[j + 1]
        left = p1[j]
        diag = p2[j]
        t = min(left, up)
        t = min(diag, t)
        cur[j + 1] = max(e, t)


@njit(cache=True, nogil=True, error_model="numpy")
def _frechet_sq(px, py, qx, qy):
    """Squared discrete Frechet distance of planar curves; ``p`` given REVERSED, len(p) >= len(q).

    The coupling table ca[i][j] = max(d(i, j), min(ca[i-1][j], ca[i][j-1], ca[i-1][j-1])) is
    swept by anti-diagonals s = i + j, whose cells are independent (a row sweep would chain
    every cell to the previous one). Three diagonals of len(q) + 1 slots are kept, slot j + 1
    for column j; slot 0 stays +inf as the j - 1 < 0 sentinel, as do slots never written.
    Squared distances order like distances, so the caller takes one square root.
    """
    n = px.shape[0]
    m = qx.shape[0]
    cur = np.full(m + 1, np.inf)
    p1 = np.full(m + 1, np.inf)
    p2 = np.full(m + 1, np.inf)
    x = px[n - 1] - qx[0]
    y = py[n - 1] - qy[0]
    cur[1] = x * x + y * y
    for s in range(1, n + m - 1):
        cur, p1, p2 = p2, cur, p1  # p1: diagonal s - 1, p2: diagonal s - 2
        # p[i] with i = s - j sits at px[n - 1 - s + j] in the reversed array
        _diagonal(cur, p1, p2, px, py, qx, qy, n - 1 - s, max(0, s - n + 1), min(m - 1, s))
    return cur[m]


def frechet(p: np.ndarray, q: np.ndarray) -> float:
    """Discrete Frechet distance between polylines ``p`` (N, 2) and ``q`` (M, 2), Euclidean, in input units.

    1-D curves (N, 1) are accepted as points on a line.
    """
    a = np.asarray(p, dtype=np.float64)
    b = np.asarray(q, dtype=np.float64)
    if a.ndim != 2 or b.ndim != 2 or a.shape[1] != b.shape[1] or a.shape[1] not in (1, 2):
        raise ValueError(f"frechet: expected (N, 2) and (M, 2) point arrays, got {a.shape} and {b.shape}")
    if len(a) == 0 or len(b) == 0:
        raise ValueError("frechet: empty curve")
    if not (np.isfinite(a).all() and np.isfinite(b).all()):
        raise ValueError("frechet: non-finite coordinates")
    if len(b) > len(a):
        a, b = b, a  # symmetric in its arguments; the buffers span the shorter curve
    if a.shape[1] == 1:
        a = np.concatenate([a, np.zeros_like(a)], axis=1)
        b = np.concatenate([b, np.zeros_like(b)], axis=1)
    ar = a[::-1]
    sq = _frechet_sq(
        np.ascontiguousarray(ar[:, 0]), np.ascontiguousarray(ar[:, 1]),
        np.ascontiguousarray(b[:, 0]), np.ascontiguousarray(b[:, 1]),
    )
    return math.sqrt(sq)
