"""K genuinely distinct, competitive routes by penalised re-planning, and the distinctness test.

Exact Yen on a full-resolution grid returns routes one cell apart. Here each new route is the
optimum of the costmap plus a penalty that decays linearly to zero ``penalty_radius`` cells
away from the routes already kept (iterative penalty method, cf. Bader et al. 2011 for road
networks). A route is kept only if it meets the distinctness criterion of
:func:`are_distinct` against every kept route and its TRUE cost (unpenalised costmap) is
within ``1 + max_stretch`` of the optimum; a too-similar route doubles the penalty and retries.

Every search is A* guided by the exact cost-to-go of the unpenalised costmap (one Dijkstra
from the goal, kept in a :class:`PlanCache` across replans): penalties only raise edge costs,
so that field is a consistent heuristic. The penalised searches then sharpen it as Adaptive A*
does (Koenig & Likhachev 2005): a search that settles cell v at g(v) and the goal at C proves
that v's penalised cost-to-go is at least C - g(v) (else the route through v would be cheaper
than C); penalties only grow from one penalised search to the next (the bump is stamped by
max, the strength only doubles), so that bound holds for every later one and, maxed with the
field, stays consistent. The searches' cost-to-go cut (cells that cannot reach the goal within
the stretch bound even unpenalised) keeps reading the unpenalised field.

Why no penalty-aware bound is added on top (measured on bench_deploy.terrain 1024^2, first
penalised search): the penalised optimum pays 55 of penalty, mostly on the stretches it must
share with the kept route next to the start and the goal, and expands 255 k cells (453 k cells
have d(s, v) + d(v, t) below its cost). A lower bound of the penalty still to pay that is
consistent and cheap, the exact penalised cost-to-go inside a region around the goal joined to
the plain field outside by the least excess over the region's boundary, is only 0.80-0.85
there for regions of 4 k to 250 k cells (a boundary cell beside the goal enters it across the
band, paying the cone alone) and saves 3 % of the expansions. The shared stretch's penalty is a
joint property of terrain and penalty that only a penalised field over the map would bound.

On a large map (more than ``alt_cells`` cells: 4096^2 corner to corner, each penalised search
settles 26-28 % of the map, 2-2.7 s here) the alternatives are searched on the map pooled into
``p x p`` blocks (:mod:`pooled_grid`), by this same function with every length divided by ``p``,
in a second thread while the exact field of the full map is computed. Each pooled route is then
re-optimised on TRUE costs inside a corridor round its blocks at full resolution and kept if it
passes the criterion and the stretch bound there. The optimum is never pooled: it is traced in
the exact field, bit for bit the route an unpooled plan returns. One more pooled route than
needed is searched, because the pooled optimum usually refines back onto the exact one.
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from numba import njit
from scipy.spatial import cKDTree

from lightning_trav.planning.grid_search import (
    H_FIELD,
    _trace,
    cells_of,
    check_cell,
    check_costmap,
    run_search,
)
from lightning_trav.planning.path import GridPath, path_cost, traversal_weights
from lightning_trav.planning.plan_cache import PlanCache
from lightning_trav.planning.pooled_grid import block_centres, pool_factor, pooled_costs
from lightning_trav.planning.settings import DEFAULTS


def overlap_share(a: np.ndarray, b: np.ndarray, buffer: float) -> float:
    """Share of route ``a``'s cells lying within ``buffer`` cells (Euclidean) of route ``b``'s cells."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if len(a) == 0 or len(b) == 0:
        return 0.0
    d, _ = cKDTree(b).query(a, k=1, distance_upper_bound=buffer + 1e-9)
    return float(np.mean(d <= buffer + 1e-9))


def max_pairwise_overlap(routes: list[np.ndarray], buffer: float) -> float:
    """Largest ``overlap_share`` over ordered pairs of routes (0 for fewer than two)."""
    worst = 0.0
    for i, a in enumerate(routes):
        for j, b in enumerate(routes):
            if i != j:
                worst = max(worst, overlap_share(a, b, buffer))
    return worst


def are_distinct(routes: list, buffer: float = 8.0, max_overlap: float = 0.5) -> bool:
    """The distinctness criterion, for every pair of routes.

    Each route has at most ``max_overlap`` of its cells within ``buffer`` cells of the other.
    Accepts ``GridPath`` objects or (N, 2) cell arrays.
    """
    cells = [r.cells if isinstance(r, GridPath) else np.asarray(r) for r in routes]
    return max_pairwise_overlap(cells, buffer) <= max_overlap


def _distinct_from(kept: list[GridPath], cells: np.ndarray, buffer: float, max_overlap: float) -> bool:
    """``are_distinct([*kept, cells])`` for routes ``kept`` that already pass it among themselves.

    Only the pairs with the new route are measured.
    """
    return all(
        overlap_share(cells, p.cells, buffer) <= max_overlap and overlap_share(p.cells, cells, buffer) <= max_overlap
        for p in kept
    )


@njit(cache=True, nogil=True)
def _stamp_penalty(bump, rows, cols, radius):
    """bump[v] = max(bump[v], 1 - d(v, route) / radius) around the route cells, in place."""
    height, width = bump.shape
    k = math.ceil(radius)
    disk = np.zeros((2 * k + 1, 2 * k + 1))  # the stamp, computed once (the same expression per cell)
    for dr in range(-k, k + 1):
        for dc in range(-k, k + 1):
            d = math.sqrt(dr * dr + dc * dc)
            if d < radius:
                disk[dr + k, dc + k] = 1.0 - d / radius
    for i in range(rows.shape[0]):
        r0 = rows[i]
        c0 = cols[i]
        for dr in range(-k, k + 1):
            r = r0 + dr
            if r < 0 or r >= height:
                continue
            for dc in range(-k, k + 1):
                q = c0 + dc
                if q < 0 or q >= width:
                    continue
                v = disk[dr + k, dc + k]
                if v > bump[r, q]:
                    bump[r, q] = v


@njit(cache=True, nogil=True)
def _clear_around(buf, rows, cols, radius):
    """Zero ``buf`` wherever :func:`_stamp_penalty` with the same cells and radius may have written."""
    height, width = buf.shape
    k = math.ceil(radius)
    for i in range(rows.shape[0]):
        ra = max(0, rows[i] - k)
        rb = min(height, rows[i] + k + 1)
        ca = max(0, cols[i] - k)
        cb = min(width, cols[i] + k + 1)
        buf[ra:rb, ca:cb] = 0.0


@njit(cache=True, nogil=True)
def _tighten(h, g, pos, touched, nt, total):
    """h[v] = max(h[v], total - g[v]) on the cells the last search settled (Adaptive A*)."""
    for i in range(nt):
        v = touched[i]
        if pos[v] == -2:
            h[v] = max(h[v], total - g[v])


def _refine(w, shape, cells, si, ti, to_goal, hmax, radius, length_weight, cache, bump=None, strength=0.0):
    """The cheapest route inside the ``radius`` corridor around ``cells``; None if none there.

    On TRUE costs, or on ``w + strength * bump`` when a penalty ``bump`` is given.
    """
    corridor = cache.corridor.reshape(shape)
    _stamp_penalty(corridor, cells[:, 0], cells[:, 1], radius + 1.0)  # > 0 within radius + 1
    g, parent, _ = run_search(
        w, shape, si, ti, length_weight=length_weight, hmode=H_FIELD, hfield=to_goal, hmax=hmax,
        allow=cache.corridor, space=cache.space, bump=bump, strength=strength,
    )
    out = cells_of(_trace(parent, si, ti), shape[1]) if np.isfinite(g[ti]) else None
    cache.space.reset()
    _clear_around(corridor, cells[:, 0], cells[:, 1], radius + 1.0)
    return out


def _pooled_routes(c, s, t, p, k, kw, cache) -> list[GridPath]:
    """The distinct mode on the map pooled into ``p x p`` blocks (lengths in blocks), ``k`` routes."""
    pooled = pooled_costs(c, p, kw["lethal"], (s, t))
    scaled = {**kw, "buffer": kw["buffer"] / p, "penalty_radius": kw["penalty_radius"] / p,
              "refine_radius": kw["refine_radius"] / p}
    return distinct_alternatives(pooled, (s[0] // p, s[1] // p), (t[0] // p, t[1] // p), k, cache=cache,
                                 alt_cells=pooled.size, **scaled)


def _pooled_job(c, s, t, p, k, kw, cache) -> list[GridPath]:
    """The second thread's work: the map's search buffers (paged in while the field is computed), the pooled routes."""
    if cache.buffers(c.shape):
        cache.page_in()
    return _pooled_routes(c, s, t, p, k, kw, cache.pooled())


def _from_pooled(coarse, c, w, p, si, ti, to_goal, hmax, kept, k, limit, kw, cache):
    """``kept`` (the exact optimum) and the pooled routes brought to full resolution, in the pooled order.

    As a penalised route of the unpooled loop: each is re-optimised on TRUE costs inside a
    corridor round its blocks (``refine_radius`` cells beyond them; skipped when it is 0) and, if
    that slides back onto a kept route, on the penalised costs (the penalty stamped round the
    routes kept so far) inside the blocks' own corridor; the first that passes the criterion is
    kept if it is within the stretch limit.
    """
    lw, radius, refine = kw["length_weight"], kw["penalty_radius"], kw["refine_radius"]
    corridors = ([(refine + p - 1, None)] if refine > 0 else []) + [(p - 1, cache.bump)]
    bump = cache.bump.reshape(c.shape)
    for path in kept:
        _stamp_penalty(bump, path.cells[:, 0], path.cells[:, 1], radius)
    try:
        for route in coarse:
            if len(kept) == k:
                break
            centres = block_centres(route.cells, p, c.shape)
            candidates = (_refine(w, c.shape, centres, si, ti, to_goal, hmax, r, lw, cache, pen, kw["penalty"])
                          for r, pen in corridors)
            cells = next((x for x in candidates
                          if x is not None and _distinct_from(kept, x, kw["buffer"], kw["max_overlap"])), None)
            if cells is None:
                continue
            cost = path_cost(c, cells, length_weight=lw, lethal=kw["lethal"])
            if cost <= limit:
                kept.append(GridPath(cells, cost))
                _stamp_penalty(bump, cells[:, 0], cells[:, 1], radius)
    finally:  # the penalty buffer goes back all 0
        for path in kept:
            _clear_around(bump, path.cells[:, 0], path.cells[:, 1], radius)
    return sorted(kept, key=lambda r: r.cost)


def distinct_alternatives(
    cost: np.ndarray,
    start: tuple[int, int],
    goal: tuple[int, int],
    k: int = 4,
    *,
    length_weight: float = DEFAULTS.length_weight,
    lethal: float = DEFAULTS.lethal,
    buffer: float = DEFAULTS.buffer,
    max_overlap: float = DEFAULTS.max_overlap,
    max_stretch: float = DEFAULTS.max_stretch,
    penalty: float = DEFAULTS.penalty,
    penalty_radius: float | None = DEFAULTS.penalty_radius,
    tries: int = DEFAULTS.tries,
    refine_radius: float | None = DEFAULTS.refine_radius,
    alt_cells: int = DEFAULTS.alt_cells,
    cache: PlanCache | None = None,
) -> list[GridPath]:
    """Up to ``k`` routes, the optimum first, pairwise distinct and each competitive.

    Pairwise they pass :func:`are_distinct` (``buffer``, ``max_overlap``), and each has TRUE
    cost <= (1 + ``max_stretch``) x optimum.

    ``penalty`` (cost per cell of length, added at a kept route and decaying to 0 at
    ``penalty_radius``, default 2 x ``buffer``) doubles up to ``tries`` times when a re-planned
    route is still too close. Each penalised route is then re-optimised on the TRUE costs inside
    a corridor of ``refine_radius`` cells around it (default ``buffer`` / 2), which undoes the
    penalty's push away from the shared ends. Fewer than ``k`` routes means no further
    competitive distinct route was found. Routes come in increasing TRUE (unpenalised) cost,
    which ``GridPath.cost`` holds. On a map of more than ``alt_cells`` cells the alternatives
    are searched on the map pooled into blocks (:mod:`pooled_grid`), in a second thread while
    the exact field is computed, then brought to full resolution; the optimum never is pooled.
    ``cache``: a :class:`PlanCache` kept across replans (same
    routes as without it, faster towards a goal already planned for).
    """
    c = check_costmap(cost, length_weight)
    s = check_cell(c.shape, start, "start")
    t = check_cell(c.shape, goal, "goal")
    width = c.shape[1]
    radius = 2.0 * buffer if penalty_radius is None else float(penalty_radius)
    refine = 0.5 * buffer if refine_radius is None else float(refine_radius)
    w = traversal_weights(c, lethal)
    si, ti = s[0] * width + s[1], t[0] * width + t[1]
    if not (w[si] < np.inf and w[ti] < np.inf) or k < 1:
        return []
    cache = PlanCache(margin=0.0) if cache is None else cache  # one plan: no wider field to keep
    p = pool_factor(c.shape, alt_cells)
    pooled = None
    if p > 1 and k > 1 and s != t:
        kw = {"length_weight": length_weight, "lethal": lethal, "max_overlap": max_overlap,
              "max_stretch": max_stretch, "penalty": penalty, "tries": tries, "buffer": buffer,
              "penalty_radius": radius, "refine_radius": refine}
        # One more than needed: the pooled optimum usually refines back onto the exact one.
        pool = ThreadPoolExecutor(1)
        pooled = pool.submit(_pooled_job, c, s, t, p, k + 1, kw, cache)
        pool.shutdown(wait=False)
    try:  # cost-to-go, settled only up to the stretch bound: cells beyond it cannot lie on a kept route
        to_goal, tree, hmax = cache.goal_field(w, c.shape, ti, si, length_weight, 1.0 + max_stretch, keep=True)
    finally:  # the pooled job is waited for whatever happens: it writes into this cache
        coarse = pooled.result() if pooled is not None else None
    cache.buffers(c.shape)  # made by the pooled job when there was one
    if not np.isfinite(to_goal[si]):
        return []
    best = cells_of(_trace(tree, ti, si)[::-1].copy(), width)
    kept = [GridPath(best, path_cost(c, best, length_weight=length_weight, lethal=lethal))]
    if si == ti:
        return kept
    limit = (1.0 + max_stretch) * kept[0].cost
    if coarse is not None:
        return _from_pooled(coarse, c, w, p, si, ti, to_goal, hmax, kept, k, limit, kw, cache)
    bump = cache.bump.reshape(c.shape)
    _stamp_penalty(bump, best[:, 0], best[:, 1], radius)
    strength = penalty
    left = tries
    space = cache.space
    sharp = cache.sharp  # the penalised searches' heuristic, sharpened after each
    np.copyto(sharp, to_goal)
    try:
        while len(kept) < k and left > 0:
            g, parent, _ = run_search(  # weights w + strength * bump: inf stays inf
                w, c.shape, si, ti, length_weight=length_weight, hmode=H_FIELD, hfield=sharp, hskip=to_goal,
                hmax=hmax, bump=cache.bump, strength=strength, space=space,
            )
            found = np.isfinite(g[ti])
            raw = cells_of(_trace(parent, si, ti), width) if found else None
            if found:
                _tighten(sharp, g, space.pos, space.touched, space.n_touched, g[ti])
            space.reset()
            if not found:
                break
            refined = raw
            if refine > 0:
                refined = _refine(w, c.shape, raw, si, ti, to_goal, hmax, refine, length_weight, cache)
            # The refined route is cheaper but may slide back towards a kept one: then try the raw.
            candidates = (r for r in (refined, raw) if r is not None)
            cells = next((r for r in candidates if _distinct_from(kept, r, buffer, max_overlap)), None)
            if cells is None:
                strength *= 2.0
                left -= 1
                continue
            true_cost = path_cost(c, cells, length_weight=length_weight, lethal=lethal)
            if true_cost > limit:
                break  # any further distinct route costs more than the stretch bound allows
            kept.append(GridPath(cells, true_cost))
            _stamp_penalty(bump, cells[:, 0], cells[:, 1], radius)
            left = tries
    finally:  # the buffers go back all 0 for the next plan, in time proportional to the routes
        for p in kept:
            _clear_around(bump, p.cells[:, 0], p.cells[:, 1], radius)
    return sorted(kept, key=lambda p: p.cost)  # the optimum stays first
