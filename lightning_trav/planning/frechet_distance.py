"""Exact discrete Frechet distance (Eiter and Mannila 1994), O(N M) time, O(min(N, M)) memory.

The coupling table ca[i][j] = max(d(i, j), min(ca[i-1][j], ca[i][j-1], ca[i-1][j-1])) is swept
by anti-diagonals s = i + j, whose cells are independent (a row sweep chains every cell to the
previous one), so the inner loop vectorises. Two cheap couplings (greedy, and equal arc-length
fraction) give an upper bound U >= d_F in O(N + M); a cell with ca > U cannot lie on an
optimal coupling, so it is set to +inf and each diagonal is only computed over the span its
two predecessors leave finite. For a planned route
against the driven path (similar curves) that band is narrow and the cost is near O(N + M);
for unrelated curves it widens to the full table. The result is exact either way: every value
is one of the point distances, selected by the same max/min as the plain DP.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_EMPTY_LO = 1 << 62  # an empty span: lo > hi
_EMPTY_HI = -(1 << 62)


@njit(cache=True, nogil=True, error_model="numpy")
def _greedy_bound_sq(px, py, qx, qy):
    """Squared cost of a greedy coupling (cheapest next pair; diagonal on ties): >= d_F^2."""
    n = px.shape[0]
    m = qx.shape[0]
    i = 0
    j = 0
    x = px[n - 1] - qx[0]
    y = py[n - 1] - qy[0]
    ub = x * x + y * y
    while i < n - 1 or j < m - 1:
        best = np.inf
        bi = i
        bj = j
        for di, dj in ((1, 1), (1, 0), (0, 1)):
            a = i + di
            b = j + dj
            if a < n and b < m:
                x = px[n - 1 - a] - qx[b]
                y = py[n - 1 - a] - qy[b]
                e = x * x + y * y
                if e < best:
                    best = e
                    bi = a
                    bj = b
        i = bi
        j = bj
        ub = max(ub, best)
    return ub


@njit(cache=True, nogil=True, error_model="numpy")
def _arclength_bound_sq(px, py, qx, qy):
    """Squared cost of the coupling that walks both curves at the same arc-length fraction: >= d_F^2.

    For similar curves (a route and the path driven along it) this is close to d_F, which keeps
    the pruned band narrow; the greedy coupling is the better bound for some others.
    """
    n = px.shape[0]
    m = qx.shape[0]
    tp = np.zeros(n)
    tq = np.zeros(m)
    for i in range(1, n):  # p is reversed: logical point i is px[n - 1 - i]
        tp[i] = tp[i - 1] + math.hypot(px[n - 1 - i] - px[n - i], py[n - 1 - i] - py[n - i])
    for j in range(1, m):
        tq[j] = tq[j - 1] + math.hypot(qx[j] - qx[j - 1], qy[j] - qy[j - 1])
    if tp[n - 1] > 0:
        tp /= tp[n - 1]
    if tq[m - 1] > 0:
        tq /= tq[m - 1]
    i = 0
    j = 0
    x = px[n - 1] - qx[0]
    y = py[n - 1] - qy[0]
    ub = x * x + y * y
    while i < n - 1 or j < m - 1:
        if i == n - 1:
            j += 1
        elif j == m - 1 or tp[i + 1] < tq[j + 1]:
            i += 1
        elif tq[j + 1] < tp[i + 1]:
            j += 1
        else:
            i += 1
            j += 1
        x = px[n - 1 - i] - qx[j]
        y = py[n - 1 - i] - qy[j]
        ub = max(ub, x * x + y * y)
    return ub


@njit(cache=True, nogil=True, error_model="numpy")
def _diagonal(cur, p1, p2, px, py, qx, qy, off, lo, hi, ub):
    """Cells lo..hi of one anti-diagonal; values above ``ub`` become +inf (pruned)."""
    for j in range(lo, hi + 1):
        x = px[off + j] - qx[j]
        y = py[off + j] - qy[j]
        e = x * x + y * y
        up = p1[j + 1]
        left = p1[j]
        diag = p2[j]
        # Plain selects, not min()/max(): they keep this loop vectorised under numba.
        t = up if up < left else left  # noqa: FURB136
        t = t if t < diag else diag  # noqa: FURB136
        v = t if t > e else e  # noqa: FURB136
        cur[j + 1] = v if v <= ub else np.inf


@njit(cache=True, nogil=True, error_model="numpy")
def _clear_outside(buf, lo, hi, valid_lo, valid_hi):
    """Set to +inf the slots lo..hi of ``buf`` outside its last written span valid_lo..valid_hi."""
    for x in range(lo, min(hi, valid_lo - 1) + 1):
        buf[x] = np.inf
    for x in range(max(lo, valid_hi + 1), hi + 1):
        buf[x] = np.inf


@njit(cache=True, nogil=True, error_model="numpy")
def _frechet_sq(px, py, qx, qy, ub):
    """Squared discrete Frechet distance of planar curves; ``p`` given REVERSED, len(p) >= len(q).

    Three diagonals of len(q) + 1 slots, slot j + 1 for column j, slot 0 the j - 1 < 0
    sentinel. Per diagonal: the computed span [c_lo, c_hi] (slots written) and the finite span
    [f_lo, f_hi]; the next diagonal is computed over the columns its finite predecessors reach.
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
    c_lo0, c_hi0, f_lo0, f_hi0 = 0, 0, 0, 0
    c_lo1, c_hi1, f_lo1, f_hi1 = _EMPTY_LO, _EMPTY_HI, _EMPTY_LO, _EMPTY_HI
    for s in range(1, n + m - 1):
        cur, p1, p2 = p2, cur, p1  # p1: diagonal s - 1, p2: diagonal s - 2
        c_lo2, c_hi2, f_lo2, f_hi2 = c_lo1, c_hi1, f_lo1, f_hi1
        c_lo1, c_hi1, f_lo1, f_hi1 = c_lo0, c_hi0, f_lo0, f_hi0
        lo = max(max(0, s - n + 1), min(f_lo1, f_lo2 + 1))
        hi = min(min(m - 1, s), max(f_hi1, f_hi2) + 1)
        if lo > hi:
            return np.inf  # nothing within the bound: only if ub < d_F (caller retries unbounded)
        # Reads touch p1 slots lo..hi+1 and p2 slots lo..hi; slots not written on their own
        # diagonal hold stale values from three diagonals back.
        _clear_outside(p1, lo, hi + 1, c_lo1 + 1, c_hi1 + 1)
        _clear_outside(p2, lo, hi, c_lo2 + 1, c_hi2 + 1)
        # p[i] with i = s - j sits at px[n - 1 - s + j] in the reversed array
        _diagonal(cur, p1, p2, px, py, qx, qy, n - 1 - s, lo, hi, ub)
        a = lo
        while a <= hi and cur[a + 1] == np.inf:
            a += 1
        if a > hi:
            return np.inf
        b = hi
        while cur[b + 1] == np.inf:
            b -= 1
        c_lo0, c_hi0, f_lo0, f_hi0 = lo, hi, a, b
    if c_lo0 <= m - 1 <= c_hi0:
        return cur[m]
    return np.inf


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
    args = (
        np.ascontiguousarray(ar[:, 0]), np.ascontiguousarray(ar[:, 1]),
        np.ascontiguousarray(b[:, 0]), np.ascontiguousarray(b[:, 1]),
    )
    sq = _frechet_sq(*args, min(_greedy_bound_sq(*args), _arclength_bound_sq(*args)))
    if not math.isfinite(sq):  # cannot happen with an exact bound; kept as a guard
        sq = _frechet_sq(*args, np.inf)
    return math.sqrt(sq)


def frechet_reference(p: np.ndarray, q: np.ndarray) -> float:
    """Plain full-table discrete Frechet DP (Eiter and Mannila 1994), recursion written out."""
    n, m = len(p), len(q)
    ca = [[0.0] * m for _ in range(n)]
    for i in range(n):
        for j in range(m):
            d = math.sqrt(sum((float(a) - float(b)) ** 2 for a, b in zip(p[i], q[j])))
            if i == 0 and j == 0:
                ca[i][j] = d
            elif i == 0:
                ca[i][j] = max(ca[i][j - 1], d)
            elif j == 0:
                ca[i][j] = max(ca[i - 1][j], d)
            else:
                ca[i][j] = max(min(ca[i - 1][j], ca[i - 1][j - 1], ca[i][j - 1]), d)
    return ca[n - 1][m - 1]
