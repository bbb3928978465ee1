"""The one grid search (A* / Dijkstra on the 8-connected costmap graph), compiled with numba.

Edge u->v: ``(0.5 * (w_u + w_v) + length_weight) * step`` with step 1 or sqrt(2); ``w`` is the
flat float64 weight array from :func:`traversal_weights` (``inf`` = impassable). Every planner
in this package (A*, cost-to-go fields, Yen's spur searches, penalised re-planning) calls
:func:`_search`, so there is exactly one implementation of the graph and its costs.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from lightning_trav import InputError
from lightning_trav.planning.path import GridPath, path_cost, traversal_weights
from lightning_trav.planning.settings import DEFAULTS

# Neighbour order: the bit d of a "banned" mask refers to direction d.
_DR = np.array([-1, -1, -1, 0, 0, 1, 1, 1], dtype=np.int64)
_DC = np.array([-1, 0, 1, -1, 1, -1, 0, 1], dtype=np.int64)
_STEP = np.array([math.sqrt(2.0), 1.0, math.sqrt(2.0), 1.0, 1.0, math.sqrt(2.0), 1.0, math.sqrt(2.0)])

H_NONE, H_OCTILE, H_FIELD = 0, 1, 2
MAX_FINITE = float(np.finfo(np.float64).max)  # hmax default: skip only cells at inf


def direction_of(dr: int, dc: int) -> int:
    """Index into the neighbour order of the step (dr, dc)."""
    for d in range(8):
        if _DR[d] == dr and _DC[d] == dc:
            return d
    raise ValueError(f"({dr}, {dc}) is not an 8-neighbour step")


@njit(cache=True, inline="always")
def _before(fa, ga, na, fb, gb, nb) -> bool:
    # Heap order: smaller f first; on equal f the deeper node (larger g) first, which keeps
    # A* with an exact heuristic on the optimal path instead of fanning out over ties; then the
    # smaller node id. A total order: the pop sequence, hence every route, does not depend on
    # the heap's layout, and a search that stops earlier pops a prefix of one that runs on
    # (what lets a replan reuse a cached cost-to-go field and tie exactly like a cold plan).
    if fa != fb:
        return fa < fb
    if ga != gb:
        return ga > gb
    return na < nb


_ARITY = 4  # a 4-ary heap: half the depth of a binary one, children side by side in memory


@njit(cache=True)
def _sift_up(i, f, gv, node, hkey, hg, hnode, pos):
    """Place (f, gv, node) at slot i or above, moving parents down into the hole."""
    while i > 0:
        p = (i - 1) // _ARITY
        if not _before(f, gv, node, hkey[p], hg[p], hnode[p]):
            break
        hkey[i] = hkey[p]
        hg[i] = hg[p]
        hnode[i] = hnode[p]
        pos[hnode[i]] = i
        i = p
    hkey[i] = f
    hg[i] = gv
    hnode[i] = node
    pos[node] = i


@njit(cache=True)
def _sift_down(i, size, f, gv, node, hkey, hg, hnode, pos):
    """Place (f, gv, node) at slot i or below, moving the smallest child up into the hole."""
    while True:
        first = _ARITY * i + 1
        if first >= size:
            break
        c = first
        for j in range(first + 1, min(first + _ARITY, size)):
            if _before(hkey[j], hg[j], hnode[j], hkey[c], hg[c], hnode[c]):
                c = j
        if not _before(hkey[c], hg[c], hnode[c], f, gv, node):
            break
        hkey[i] = hkey[c]
        hg[i] = hg[c]
        hnode[i] = hnode[c]
        pos[hnode[i]] = i
        i = c
    hkey[i] = f
    hg[i] = gv
    hnode[i] = node
    pos[node] = i


@njit(cache=True, nogil=True)  # nogil: searches can run in threads side by side
def _search(
    w, height, width, length_weight, source, source_banned, goal, hmode, hscale, hfield, hskip, hmax, dr, dc, step,
    g, parent, pos, hkey, hg, hnode, touched, bound_node, bound_factor, bump, strength, allow, seeds, gcap,
):
    """Best-first search from ``source``; stops at ``goal`` (or exhausts the graph if goal < 0).

    ``source_banned``: bit mask of directions whose edges out of the source are removed (Yen).
    ``hmode``: 0 none (Dijkstra), 1 octile distance x ``hscale``, 2 ``hfield`` (a cost-to-go on
    a graph whose edges are never dearer than this one's); cells whose field value exceeds
    ``hmax`` (always those at ``inf``: unreachable or beyond the field's bound) are skipped;
    ``hskip`` (when it has a cell per node, never above ``hfield``) is the field that rule reads
    instead of ``hfield``.
    Cell weights are ``w + strength * bump`` when ``bump`` has a cell per node (a penalty,
    added here so that no penalised copy of the grid is built), and cells with ``allow <= 0``
    are impassable when ``allow`` has a cell per node (a corridor); size-1 arrays mean none.
    Fills ``g`` (cost from the source) and ``parent`` (-1 none), which must come in as inf / -1
    with ``pos`` all -1 (>= 0 heap slot, -1 unseen, -2 closed); the heap is (f, g, node) in
    ``hkey``/``hg``/``hnode``. Every cell given a finite g is listed in ``touched`` so that
    :func:`_reset` can restore the arrays in time proportional to the search, not the grid.
    Bounded field: once ``bound_node`` is settled at cost g*, the search stops before settling
    any cell dearer than ``bound_factor`` x g* (or ``gcap`` from the start); cells left unsettled
    get g = inf, so every finite g is exact (a route through an inf cell costs more than the bound).
    ``seeds`` (when not empty) replace ``source``: cells whose ``g`` is already set, all pushed
    at once; cells outside them keep their g unless the search improves it (field repair).
    Returns (expanded, n_touched).
    """
    sqrt2 = math.sqrt(2.0)
    gr = goal // width if goal >= 0 else 0
    gc = goal % width if goal >= 0 else 0
    use_bump = bump.shape[0] > 1
    use_allow = allow.shape[0] > 1
    use_hskip = hskip.shape[0] > 1
    expanded = 0
    gmax = gcap
    if seeds.shape[0] > 0:
        for i in range(seeds.shape[0]):
            v = seeds[i]
            touched[i] = v
            _sift_up(i, g[v], g[v], v, hkey, hg, hnode, pos)  # heap of the first i seeds + this one
        size = nt = seeds.shape[0]
    else:
        if not (w[source] < np.inf) or (use_allow and not allow[source] > 0.0):
            return expanded, 0
        g[source] = 0.0
        touched[0] = source
        nt = 1
        hkey[0] = 0.0
        hg[0] = 0.0
        hnode[0] = source
        pos[source] = 0
        size = 1
    while size > 0:
        if hkey[0] > gmax:
            for i in range(nt):  # unsettled cells: their g is only an upper bound
                if pos[touched[i]] != -2:
                    g[touched[i]] = np.inf
            break
        u = hnode[0]
        pos[u] = -2
        size -= 1
        if size > 0:
            _sift_down(0, size, hkey[size], hg[size], hnode[size], hkey, hg, hnode, pos)
        expanded += 1
        if u == goal:
            break
        if u == bound_node:
            gmax = min(gmax, g[u] * bound_factor)
        ur = u // width
        uc = u - ur * width
        wu = w[u] + strength * bump[u] if use_bump else w[u]
        gu = g[u]
        banned = source_banned if u == source else 0
        for d in range(8):
            if (banned >> d) & 1:
                continue
            vr = ur + dr[d]
            vc = uc + dc[d]
            if vr < 0 or vr >= height or vc < 0 or vc >= width:
                continue
            v = vr * width + vc
            if pos[v] == -2:
                continue
            wv = w[v]
            if not (wv < np.inf):
                continue
            if use_allow and not allow[v] > 0.0:
                continue
            if use_bump:
                wv = wv + strength * bump[v]
            ng = gu + (0.5 * (wu + wv) + length_weight) * step[d]
            if ng < g[v]:
                if hmode == 2:
                    h = hfield[v]
                    # hskip <= hfield: read it only where hfield alone would skip
                    if not (h <= hmax) and not (use_hskip and hskip[v] <= hmax):
                        continue  # cannot reach the goal within the bound even without the extra costs
                elif hmode == 1:
                    ar = abs(vr - gr)
                    ac = abs(vc - gc)
                    lo = min(ar, ac)
                    h = ((max(ar, ac) - lo) + sqrt2 * lo) * hscale
                else:
                    h = 0.0
                if g[v] == np.inf:
                    touched[nt] = v
                    nt += 1
                g[v] = ng
                parent[v] = u
                if pos[v] == -1:
                    i = size
                    size += 1
                else:
                    i = pos[v]
                _sift_up(i, ng + h, ng, v, hkey, hg, hnode, pos)
    return expanded, nt


@njit(cache=True, nogil=True)
def _reset(g, parent, pos, touched, nt):
    for i in range(nt):
        v = touched[i]
        g[v] = np.inf
        parent[v] = -1
        pos[v] = -1


@njit(cache=True, nogil=True)
def _trace(parent, source, goal):
    """Node ids from source to goal following ``parent`` back from goal."""
    n = 1
    v = goal
    while v != source:
        v = parent[v]
        n += 1
    out = np.empty(n, dtype=np.int64)
    v = goal
    for i in range(n - 1, -1, -1):
        out[i] = v
        v = parent[v]
    return out


class SearchSpace:
    """The search's arrays for one grid size, reused across searches (Yen runs one per route cell).

    After each :func:`run_search` with this space, read ``g``/``parent``, then :meth:`reset`,
    which undoes only the cells the search touched.
    """

    def __init__(self, shape: tuple[int, int]):
        n = int(shape[0]) * int(shape[1])
        self.shape = (int(shape[0]), int(shape[1]))
        self.g = np.full(n, np.inf)
        self.parent = np.full(n, -1, dtype=np.int32)
        self.pos = np.full(n, -1, dtype=np.int32)
        self.hkey = np.empty(n, dtype=np.float64)
        self.hg = np.empty(n, dtype=np.float64)
        self.hnode = np.empty(n, dtype=np.int32)
        self.touched = np.empty(n, dtype=np.int32)
        self.n_touched = 0

    def reset(self) -> None:
        """Restore the arrays touched by the last search to their initial state."""
        _reset(self.g, self.parent, self.pos, self.touched, self.n_touched)
        self.n_touched = 0


def run_search(
    w: np.ndarray,
    shape: tuple[int, int],
    source: int,
    goal: int = -1,
    *,
    length_weight: float = DEFAULTS.length_weight,
    hmode: int = H_NONE,
    hscale: float = 0.0,
    hfield: np.ndarray | None = None,
    hskip: np.ndarray | None = None,
    hmax: float = MAX_FINITE,
    source_banned: int = 0,
    space: SearchSpace | None = None,
    bound_node: int = -1,
    bound_factor: float = math.inf,
    bump: np.ndarray | None = None,
    strength: float = 0.0,
    allow: np.ndarray | None = None,
    seeds: np.ndarray | None = None,
    gcap: float = math.inf,
    g: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, int]:
    """One search: (g, parent, expanded) as flat arrays (those of ``space`` when given: reset it after).

    ``bump``/``strength``: weights ``w + strength * bump``; ``allow``: cells with ``allow <= 0``
    impassable; ``hmax``: cells with ``hfield > hmax`` (``hskip > hmax`` when given) skipped; ``seeds``, ``gcap``: see
    :func:`_search`, with ``g`` (a field to repair in place) instead of the space's own.
    """
    sp = SearchSpace(shape) if space is None else space
    if sp.n_touched:
        raise RuntimeError("run_search: SearchSpace not reset after its last search")
    hf = hfield if hfield is not None else _NONE
    expanded, sp.n_touched = _search(
        w, int(shape[0]), int(shape[1]), float(length_weight), int(source), int(source_banned), int(goal),
        int(hmode), float(hscale), hf, _NONE if hskip is None else hskip, float(hmax), _DR, _DC, _STEP,
        sp.g if g is None else g, sp.parent, sp.pos, sp.hkey, sp.hg, sp.hnode, sp.touched, int(bound_node),
        float(bound_factor), _NONE if bump is None else bump.ravel(), float(strength),
        _NONE if allow is None else allow.ravel(), _NO_SEEDS if seeds is None else seeds, float(gcap),
    )
    return sp.g if g is None else g, sp.parent, expanded


_NONE = np.zeros(1, dtype=np.float64)  # a size-1 array: no field / penalty / corridor
_NO_SEEDS = np.zeros(0, dtype=np.int64)


def check_costmap(cost: np.ndarray, length_weight: float) -> np.ndarray:
    """The costmap as a 2-D array; rejects shapes and values the search cannot be exact on."""
    c = np.asarray(cost)
    if c.ndim != 2 or c.size == 0:
        raise InputError(f"costmap: expected a non-empty 2-D array, got shape {c.shape}")
    if length_weight < 0 or not math.isfinite(length_weight):
        raise InputError(f"costmap: length_weight must be finite and >= 0, got {length_weight}")
    lo = np.nanmin(c) if np.isfinite(c).any() else 0.0
    if lo < 0:
        raise InputError(f"costmap: negative cost {float(lo):.4g}; costs must be >= 0 (C = 1 - T in [0, 1])")
    return c


def check_cell(shape: tuple[int, int], cell, what: str) -> tuple[int, int]:
    """(row, col) as ints, or ``InputError`` when off the grid."""
    r, c = int(cell[0]), int(cell[1])
    if not (0 <= r < shape[0] and 0 <= c < shape[1]):
        raise InputError(f"costmap: {what} cell ({r}, {c}) is outside the {shape[0]}x{shape[1]} grid")
    return r, c


def min_step_cost(w: np.ndarray, length_weight: float) -> float:
    """Smallest cost per cell of length of any edge: scales the octile heuristic admissibly."""
    finite = w[np.isfinite(w)]
    return (float(finite.min()) if finite.size else 0.0) + length_weight


def cells_of(nodes: np.ndarray, width: int) -> np.ndarray:
    """(N, 2) int64 row/col of flat node ids."""
    return np.stack([nodes // width, nodes % width], axis=1).astype(np.int64)


def astar(
    cost: np.ndarray,
    start: tuple[int, int],
    goal: tuple[int, int],
    *,
    length_weight: float = DEFAULTS.length_weight,
    lethal: float = DEFAULTS.lethal,
) -> GridPath | None:
    """Optimal 8-connected route from ``start`` to ``goal`` (row, col); None if unreachable.

    Octile heuristic scaled by the cheapest per-cell step cost, hence consistent: the route is
    exactly optimal. Start or goal on an impassable cell gives None; off the grid, InputError.
    """
    c = check_costmap(cost, length_weight)
    s = check_cell(c.shape, start, "start")
    t = check_cell(c.shape, goal, "goal")
    w = traversal_weights(c, lethal)
    width = c.shape[1]
    si, ti = s[0] * width + s[1], t[0] * width + t[1]
    if not (w[si] < np.inf and w[ti] < np.inf):
        return None
    g, parent, _ = run_search(
        w, c.shape, si, ti, length_weight=length_weight, hmode=H_OCTILE, hscale=min_step_cost(w, length_weight)
    )
    if not np.isfinite(g[ti]):
        return None
    cells = cells_of(_trace(parent, si, ti), width)
    return GridPath(cells, path_cost(c, cells, length_weight=length_weight, lethal=lethal))


def dijkstra_field(
    cost: np.ndarray,
    source: tuple[int, int],
    *,
    length_weight: float = DEFAULTS.length_weight,
    lethal: float = DEFAULTS.lethal,
) -> np.ndarray:
    """Cost (cell units) from ``source`` to every cell, float64 (H, W), ``inf`` where unreachable.

    Edges are symmetric, so this is also every cell's cost-to-go to ``source``.
    """
    c = check_costmap(cost, length_weight)
    s = check_cell(c.shape, source, "source")
    w = traversal_weights(c, lethal)
    g, _, _ = run_search(w, c.shape, s[0] * c.shape[1] + s[1], -1, length_weight=length_weight)
    return g.reshape(c.shape)
