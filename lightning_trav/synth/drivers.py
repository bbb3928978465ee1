"""Drivers: who goes where, on which route.

Each plans on the hidden true cost seen through their own noise (a perturbed cost and their own
preference weights).

Popular origin-destination pairs are driven by many drivers: their routes, planned on mildly
perturbed costs, pile up in one dense corridor. A few drivers between the same ends avoid that
corridor (a penalty around it) and give the sparse alternatives: they are in a hurry and tolerant
of rough ground (a cost exponent well below 1 flattens the difference between a track and the
meadow or scrub beside it, and their length term is 3-6 times larger), so they cut across what
the others drive around, and their routes are physically worse, as the few traces off the
popular way usually are in real driving logs. Some traces chain a free leg
to another node, some start or end outside the scene, a few are walkers or parked vehicles.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from lightning_trav.geo.polyline import cumulative_length, polyline_length
from lightning_trav.planning import astar, snap_to_traversable
from lightning_trav.synth.geometry import (
    cells_to_polyline,
    distance_to,
    smooth_walk,
)
from lightning_trav.synth.noise import fbm

MIN_TRACE_M, MAX_TRACE_M = 300.0, 2000.0


@dataclass
class Driver:
    """One person's habits: how they weigh cost vs distance and how they drive."""

    cruise_mps: float
    gamma: float  # cost exponent: < 1 tolerates rough ground, > 1 avoids it
    noise_sigma: float  # strength of their private misjudgement of the cost
    length_weight: float  # planner's per-cell length term: hurry vs comfort
    lateral_offset_m: float
    lat_accel: float  # comfortable lateral acceleration in bends (m/s^2)
    gps_sigma_m: float
    gps_tau_s: float  # correlation time of the GPS error

    def to_dict(self) -> dict:
        """JSON form (rounded)."""
        return {k: round(float(v), 4) for k, v in asdict(self).items()}


@dataclass
class TracePlan:
    """A trace to be driven: its polyline (local metres) and the ground truth about it."""

    id: str
    kind: str  # "vehicle" | "walking" | "stationary"
    route: str | None  # "dense" | "alternative" | "free" (vehicle), None otherwise
    od_pair: str | None
    driver: Driver
    xy: np.ndarray
    legs: list[dict] = field(default_factory=list)
    outside_m: float = 0.0
    deviation_m: float | None = None  # alternative: largest distance from the dense route


def make_driver(rng: np.random.Generator, kind: str = "vehicle") -> Driver:
    """Draw a driver (or walker)."""
    if kind == "walking":
        cruise = rng.uniform(1.0, 1.5)
        gps = rng.uniform(2.0, 3.5)  # phone GPS
    else:
        cruise = rng.uniform(5.0, 12.0)
        gps = rng.uniform(1.0, 3.0)
    return Driver(cruise, rng.uniform(0.85, 1.2), rng.uniform(0.05, 0.2), rng.uniform(0.03, 0.12),
                  rng.uniform(-0.6, 0.6), rng.uniform(1.2, 2.5), gps, rng.uniform(15.0, 60.0))


def perceived_cost(rng: np.random.Generator, cost: np.ndarray, res: float, drv: Driver) -> np.ndarray:
    """The cost as this driver judges it: c**gamma times smooth log-normal noise; lethal stays lethal."""
    n = fbm(rng, cost.shape, res, [35.0, 12.0], [1.0, 0.5])
    c = np.clip(cost.astype(np.float64) ** drv.gamma * np.exp(drv.noise_sigma * n), 0.0, 0.97)
    c[cost >= 1.0] = 1.0
    return c.astype(np.float32)


def _cell(p: np.ndarray, res: float, shape: tuple[int, int]) -> tuple[int, int]:
    return int(np.clip(p[1] // res, 0, shape[0] - 1)), int(np.clip(p[0] // res, 0, shape[1] - 1))


def _side_of(p: np.ndarray, size: float) -> int | None:
    """Which scene edge an entry sits on (0 north, 1 east, 2 south, 3 west)."""
    for side, ok in enumerate((p[1] <= 1.0, p[0] >= size - 1.0, p[1] >= size - 1.0, p[0] <= 1.0)):
        if ok:
            return side
    return None


def _lead(rng: np.random.Generator, p: np.ndarray, side: int, length: float) -> np.ndarray:
    """A road outside the scene leading away from edge point ``p`` (first point = p)."""
    heading = (-np.pi / 2, 0.0, np.pi / 2, np.pi)[side] + rng.uniform(-0.35, 0.35)
    return smooth_walk(rng, p, heading, length, 2.0, 0.015)


def _truncate(xy: np.ndarray, max_len: float) -> np.ndarray:
    d = cumulative_length(xy)
    if d[-1] <= max_len:
        return xy
    k = int(np.searchsorted(d, max_len))
    return xy[: max(k, 2)]


class RoutePlanner:
    """Plans every trace of one scene on its true cost grid."""

    def __init__(self, rng: np.random.Generator, cost: np.ndarray, res: float, nodes: np.ndarray,
                 n_entries: int, size: float):
        self.rng, self.cost, self.res, self.size = rng, cost, res, size
        self.nodes = nodes
        self.n_entries = n_entries
        # Unbounded radius: a node never fails to snap unless the whole scene is lethal.
        self.cells = [snap_to_traversable(cost, _cell(p, res, cost.shape), radius=float(sum(cost.shape)))
                      for p in nodes]

    def leg(self, c: np.ndarray, a: int, b: int, lw: float) -> np.ndarray | None:
        """Route cells between nodes a and b on costmap ``c``."""
        p = astar(c, self.cells[a], self.cells[b], length_weight=lw)
        return None if p is None else p.cells

    def polyline(self, cells: np.ndarray) -> np.ndarray:
        """Driven line of a route: smoothed through the cell centres."""
        return cells_to_polyline(cells, self.res, simplify_m=1.0, smooth=3)

    def add_leads(self, xy: np.ndarray, first: int, last: int) -> tuple[np.ndarray, float]:
        """Extend a route beyond the scene where it starts or ends at an edge entry."""
        outside = 0.0
        for end, node in ((0, first), (1, last)):
            side = _side_of(self.nodes[node], self.size) if node < self.n_entries else None
            if side is None or self.rng.random() > 0.5:
                continue
            length = float(self.rng.uniform(40.0, 200.0))
            lead = _lead(self.rng, self.nodes[node], side, length)
            outside += polyline_length(lead)
            xy = np.vstack([lead[::-1], xy]) if end == 0 else np.vstack([xy, lead])
        return xy, outside

    def pick_pairs(self, n: int) -> list[tuple[int, int]]:
        """Popular OD pairs: far apart, preferring through-traffic between edge entries."""
        cand, wts = [], []
        for a in range(len(self.nodes)):
            for b in range(a + 1, len(self.nodes)):
                if np.hypot(*(self.nodes[a] - self.nodes[b])) >= 0.45 * self.size:
                    cand.append((a, b))
                    wts.append(2.0 if (a < self.n_entries and b < self.n_entries) else 1.0)
        if not cand:
            return []
        wts = np.array(wts) / np.sum(wts)
        pick = self.rng.choice(len(cand), size=min(n, len(cand)), replace=False, p=wts)
        return [cand[int(i)] for i in pick]

    def plan_all(self, scene: str) -> tuple[list[dict], list[TracePlan]]:
        """All traces of the scene and the OD-pair ground truth."""
        rng = self.rng
        od_pairs, plans = [], []
        k = 0
        for pi, (a, b) in enumerate(self.pick_pairs(int(rng.integers(3, 5)))):
            ref = self.leg(self.cost, a, b, 0.08)
            if ref is None:
                continue
            od = {"id": f"od{pi}", "nodes": [a, b], "start": self.nodes[a].round(2).tolist(),
                  "goal": self.nodes[b].round(2).tolist(), "dense_traces": [], "alternative_traces": [],
                  "reference_length_m": round(polyline_length(self.polyline(ref)), 1)}
            ref_mask = np.zeros(self.cost.shape, dtype=bool)
            ref_mask[ref[:, 0], ref[:, 1]] = True
            d_ref = distance_to(ref_mask, self.res)
            ends = np.minimum(distance_to(self._mask_at(a), self.res), distance_to(self._mask_at(b), self.res))
            penalty = 0.6 * np.exp(-((d_ref / 7.0) ** 2)) * np.clip((ends - 15.0) / 20.0, 0.0, 1.0)
            n_dense, n_alt = int(rng.integers(5, 10)), int(rng.integers(1, 4))
            for j in range(n_dense + n_alt):
                route = "dense" if j < n_dense else "alternative"
                drv = make_driver(rng)
                if route == "alternative":  # shortcutters (see the module docstring)
                    drv.length_weight *= float(rng.uniform(3.0, 6.0))
                    drv.gamma = float(rng.uniform(0.3, 0.5))
                c = perceived_cost(rng, self.cost, self.res, drv)
                if route == "alternative":
                    c = np.where(c >= 1.0, c, np.minimum(c + penalty, 0.97)).astype(np.float32)
                s, t = (a, b) if rng.random() < 0.5 else (b, a)
                cells = self.leg(c, s, t, drv.length_weight)
                if cells is None:
                    continue
                tid = f"{scene}_t{k:03d}"
                k += 1
                plan = self._finish(tid, "vehicle", route, od["id"], drv, c, [(s, t, cells, route)])
                if route == "alternative":
                    plan.deviation_m = round(float(d_ref[cells[:, 0], cells[:, 1]].max()), 1)
                od["dense_traces" if route == "dense" else "alternative_traces"].append(tid)
                plans.append(plan)
            od_pairs.append(od)
        for _ in range(int(rng.integers(1, 3))):  # walkers: slow, on foot, tolerate rough ground
            drv = make_driver(rng, "walking")
            c = np.where(self.cost >= 1.0, 1.0, np.sqrt(self.cost) * 0.6).astype(np.float32)
            a, b = [int(i) for i in rng.choice(len(self.nodes), size=2, replace=False)]
            cells = self.leg(c, a, b, 0.2)
            if cells is None:
                continue
            tid = f"{scene}_t{k:03d}"
            k += 1
            plans.append(self._finish(tid, "walking", None, None, drv, c, [(a, b, cells, "free")], max_len=900.0))
        if rng.random() < 0.6:  # a parked vehicle: one spot on a way, GPS jitter only
            drv = make_driver(rng)
            a = int(rng.integers(len(self.nodes)))
            tid = f"{scene}_t{k:03d}"
            k += 1
            plans.append(TracePlan(tid, "stationary", None, None, drv, self.nodes[a][None].copy()))
        return od_pairs, plans

    def _mask_at(self, node: int) -> np.ndarray:
        m = np.zeros(self.cost.shape, dtype=bool)
        m[self.cells[node]] = True
        return m

    def _finish(self, tid: str, kind: str, route: str | None, od: str | None, drv: Driver, c: np.ndarray,
                legs: list[tuple[int, int, np.ndarray, str]], max_len: float = MAX_TRACE_M) -> TracePlan:
        """Chain free legs until the trace is long enough (maybe more), add outside leads, cap length."""
        rng = self.rng
        want = float(rng.uniform(MIN_TRACE_M, min(1500.0, max_len)))
        lw = drv.length_weight if kind == "vehicle" else 0.2
        xy = self.polyline(legs[0][2])
        last = legs[0][1]
        tries = 0
        while (polyline_length(xy) < want or (kind == "vehicle" and rng.random() < 0.25)) and tries < 4:
            tries += 1
            nxt = int(rng.integers(len(self.nodes)))
            if nxt == last:
                continue
            cells = self.leg(c, last, nxt, lw)
            if cells is None:
                continue
            legs.append((last, nxt, cells, "free"))
            xy = np.vstack([xy, self.polyline(cells)[1:]])
            last = nxt
        outside = 0.0
        if kind == "vehicle":
            xy, outside = self.add_leads(xy, legs[0][0], last)
        xy = _truncate(xy, max_len)
        legs_d = [{"from": s, "to": t, "route": r} for s, t, _, r in legs]
        return TracePlan(tid, kind, route, od, drv, xy, legs_d, round(outside, 1))
