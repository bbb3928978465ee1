"""The goal's cost-to-go field by a bucketed Dijkstra (Dial), bit for bit the heap search's field and tree.

The distinct mode starts from one bounded Dijkstra from the goal over most of the map; the 4-ary
heap of :func:`grid_search._search` costs a log factor per cell there. Buckets of width half the
cheapest edge make every relaxation land at least one bucket further on, so the cells of one
bucket are all final when it is reached and can be settled in any order (label-setting, exact).

Why the result is the heap search's, bit for bit: a cell's g is the least ``g_u + edge`` over
the neighbours settled before it, and those are exactly the neighbours with ``g_u < g_v`` in
either search (an edge dearer than rounding can absorb never gives a neighbour with
``g_u >= g_v`` a candidate ``<= g_v``), with the same float expression, so the fields agree by
induction. The heap search's parent is the first settled neighbour giving the final g, i.e.
the one of least (g, id) (its total order pops equal g by id): :func:`canonical_parents`
applies that rule afterwards. Where its precondition fails (an edge of cost 0, a field so large
that rounding could absorb the cheapest edge, a bound factor below 1) the heap search runs.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from lightning_trav.planning.grid_search import _DC, _DR, _STEP, SearchSpace, run_search

_NO_SEEDS = np.zeros(0, dtype=np.int64)
_ABSORB = 2.0**-40  # an edge this small relative to g could vanish in the sum's rounding


@njit(cache=True, nogil=True)
def canonical_parents(field, w, tree, cells, height, width, length_weight):
    """tree[v] = the neighbour of least (cost, id) whose cost plus the edge gives v's cost."""
    for v in cells:
        gv = field[v]
        if not (gv < np.inf):
            continue
        vr = v // width
        vc = v - vr * width
        best_g = np.inf
        best_u = -1
        for d in range(8):
            ur = vr + _DR[d]
            uc = vc + _DC[d]
            if 0 <= ur < height and 0 <= uc < width:
                u = ur * width + uc
                gu = field[u]
                gives = gu < np.inf and w[u] < np.inf and gu + (0.5 * (w[u] + w[v]) + length_weight) * _STEP[d] == gv
                if gives and (gu < best_g or (gu == best_g and u < best_u)):
                    best_g = gu
                    best_u = u
        tree[v] = best_u


@njit(cache=True, nogil=True, inline="always")
def _push(v, b, head, node, nxt, free, used):
    """Cell ``v`` into bucket ``b``: an entry from the free list, else a new one (the pool doubles when full)."""
    if free != -1:
        f = free
        free = nxt[f]
    else:
        if used == node.shape[0]:
            node2 = np.empty(2 * used, dtype=np.int32)
            nxt2 = np.empty(2 * used, dtype=np.int64)
            node2[:used] = node[:used]
            nxt2[:used] = nxt[:used]
            node = node2
            nxt = nxt2
        f = used
        used += 1
    node[f] = v
    nxt[f] = head[b]
    head[b] = f
    return node, nxt, free, used


@njit(cache=True, nogil=True)
def _bucket_search(
    w, height, width, length_weight, source, bound_node, bound_factor, e_min, e_max, dr, dc, step, g, parent, seeds,
    gcap,
):
    """Dijkstra from ``source`` with the bound of ``_search``, into ``g``/``parent``: the largest settled g.

    ``g`` comes in inf except where ``seeds`` (when not empty: they replace ``source``) hold
    their costs and, in a field repair, the cells outside the repaired region hold final ones;
    ``gcap`` caps the settled costs as ``_search``'s. Buckets of width ``e_min / 2`` (``e_min``
    the cheapest edge, > 0) in a ring long enough for the dearest edge ``e_max``; seeds enter
    (in cost order) when their bucket comes up, so the ring always spans the pending entries.
    Entries are lazy (a cell may sit in several buckets, only its first pop counts) and
    recycled through a free list, so memory follows the frontier. A cell's parent is its
    neighbour of least (g, id) giving its final g (the rule of :func:`canonical_parents`, kept
    as candidates arrive: all of them are settled before it).
    """
    n = height * width
    state = np.zeros(n, dtype=np.uint8)  # 0 untouched, 1 reached, 2 settled
    inv = 2.0 / e_min
    nb = int(e_max * inv) + 3
    head = np.full(nb, -1, dtype=np.int64)
    node = np.empty(1 << 16, dtype=np.int32)
    nxt = np.empty(1 << 16, dtype=np.int64)
    free = -1
    used = 0
    if seeds.shape[0] == 0:
        seeds = np.array([source], dtype=np.int64)
        g[source] = 0.0
    seeds = seeds[np.argsort(g[seeds], kind="mergesort")]
    for v in seeds:
        state[v] = 1
    nseed = seeds.shape[0]
    si = 0
    pending = 0
    gmax = gcap
    top = 0.0
    cur = int(g[seeds[0]] * inv)
    while pending > 0 or si < nseed:
        if pending == 0:
            cur = max(cur, int(g[seeds[si]] * inv))  # skip the empty buckets up to the next seed
        if (cur - 1) / inv > gmax:  # every entry left holds a cell dearer than the bound
            break
        b = cur % nb
        while si < nseed and int(g[seeds[si]] * inv) <= cur:
            node, nxt, free, used = _push(seeds[si], b, head, node, nxt, free, used)
            pending += 1
            si += 1
        while head[b] != -1:
            e = head[b]
            head[b] = nxt[e]
            u = node[e]
            nxt[e] = free
            free = e
            pending -= 1
            if state[u] == 2 or g[u] > gmax:
                continue
            state[u] = 2
            gu = g[u]
            top = gu
            if u == bound_node:
                gmax = min(gmax, gu * bound_factor)
            ur = u // width
            uc = u - ur * width
            wu = w[u]
            for d in range(8):
                vr = ur + dr[d]
                vc = uc + dc[d]
                if vr < 0 or vr >= height or vc < 0 or vc >= width:
                    continue
                v = vr * width + vc
                if state[v] == 2:
                    continue
                wv = w[v]
                if not (wv < np.inf):
                    continue
                ng = gu + (0.5 * (wu + wv) + length_weight) * step[d]  # the heap search's expression
                if ng == g[v] and state[v] == 1 and (gu < g[parent[v]] or (gu == g[parent[v]] and u < parent[v])):
                    parent[v] = u  # a tie: the heap search's first settled of equal g has the least id
                elif ng < g[v]:
                    g[v] = ng
                    parent[v] = u
                    state[v] = 1
                    node, nxt, free, used = _push(v, int(ng * inv) % nb, head, node, nxt, free, used)
                    pending += 1
        cur += 1
    for v in range(n):
        if state[v] == 1:
            g[v] = np.inf  # reached but unsettled: only an upper bound, as in the heap search
            parent[v] = -1
    return top


def goal_field(
    w: np.ndarray, shape: tuple[int, int], goal: int, bound_node: int, bound_factor: float, length_weight: float,
    out: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(g, parent) of ``run_search(w, shape, goal, -1, bound_node=..., bound_factor=...)`` on its settled cells.

    Cells left at ``inf`` have parent -1 here (the heap search may leave a stale id there; no
    reader follows a parent out of an ``inf`` cell). ``out``: a (float64, int32) pair of flat
    arrays of the grid's size to write into and return (a replan's old field): refilling them
    costs a pass over memory already mapped, a new pair costs the page faults of ~200 MB at 4096².
    """
    e_min, e_max = _edge_range(w, length_weight)
    h, wd = int(shape[0]), int(shape[1])
    if e_min > 0 and bound_factor >= 1.0 and w[goal] < np.inf and e_max / e_min < 1e6:
        if out is None:
            g = np.full(h * wd, np.inf)
            tree = np.full(h * wd, -1, dtype=np.int32)
        else:
            g, tree = out
            g.fill(np.inf)
            tree.fill(-1)
        top = _bucket_search(w, h, wd, float(length_weight), int(goal), int(bound_node), float(bound_factor),
                             e_min, e_max, _DR, _DC, _STEP, g, tree, _NO_SEEDS, math.inf)
        if e_min > top * _ABSORB:
            return g, tree
    g, tree, _ = run_search(w, shape, goal, -1, length_weight=length_weight, bound_node=bound_node,
                            bound_factor=bound_factor)
    return g, tree


def repair_field(
    w: np.ndarray, shape: tuple[int, int], field: np.ndarray, seeds: np.ndarray, gcap: float, length_weight: float,
    space: SearchSpace,
) -> None:
    """Settle again, in ``field`` in place, the cleared cells from ``seeds`` (their costs set), up to ``gcap``.

    The field values of ``run_search(..., seeds=seeds, gcap=gcap, g=field)``; parents are left
    to :func:`canonical_parents` (``space`` serves the heap search where it runs instead).
    """
    e_min, e_max = _edge_range(w, length_weight)
    h, wd = int(shape[0]), int(shape[1])
    if seeds.size == 0:
        return
    if e_min > 0 and e_max / e_min < 1e6:
        # The search's parents are discarded: the space's parent array (all -1 between searches)
        # serves as scratch and is filled back, a pass over mapped memory instead of a new array.
        scratch = space.parent
        _bucket_search(w, h, wd, float(length_weight), -1, -1, math.inf, e_min, e_max, _DR, _DC, _STEP, field,
                       scratch, seeds, float(gcap))
        scratch.fill(-1)
        return
    run_search(w, shape, int(seeds[0]), -1, length_weight=length_weight, space=space, seeds=seeds, gcap=gcap, g=field)
    space.reset()


@njit(cache=True, nogil=True)
def finite_range(w):
    """(min, max) of the finite weights in one pass (no boolean copy of the map); (inf, -inf) when none."""
    lo = np.inf
    hi = -np.inf
    for x in w:
        if x < np.inf:  # inf and NaN alike are impassable
            lo = min(lo, x)
            hi = max(hi, x)
    return lo, hi


def _edge_range(w: np.ndarray, length_weight: float) -> tuple[float, float]:
    """(cheapest, dearest) edge of the graph: 0, 0 when every cell is impassable."""
    lo, hi = finite_range(w)
    if not lo < np.inf:
        return 0.0, 0.0
    return float(lo) + length_weight, (float(hi) + length_weight) * math.sqrt(2.0)
