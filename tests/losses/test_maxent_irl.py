"""Soft value iteration and the MaxEnt IRL term against exact values on tiny hand-built grids."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from lightning_trav.data.training.heatmaps import gaussian_heatmap
from lightning_trav.losses import TravLoss, expected_visitation, maxent_irl_nll, maxent_irl_term, soft_values
from lightning_trav.losses.maxent_irl import BIG, MOVES, STEPS, edge_costs
from lightning_trav.planning import astar

LW = 0.05


@pytest.fixture(autouse=True)
def _one_thread():
    """Tiny grids: thread hand-offs cost more than the arithmetic (much more on a busy machine)."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def _flat(cells: list[tuple[int, int]], width: int) -> torch.Tensor:
    return torch.tensor([r * width + c for r, c in cells])


def _enumerate(cost: np.ndarray, start, goal, beta: float, horizon: int, allowed=None):
    """Brute force: every route start->goal (the goal ends it) of <= horizon steps -> (V, visitation)."""
    h, w = cost.shape
    weights, visits = [], []

    def walk(route, acc):
        r, c = route[-1]
        if (r, c) == goal:
            v = np.zeros((h, w))
            for (r0, c0), (r1, c1) in zip(route, route[1:]):
                step = math.hypot(r1 - r0, c1 - c0)
                v[r0, c0] += 0.5 * step
                v[r1, c1] += 0.5 * step
            weights.append(math.exp(-beta * acc))
            visits.append(v)
            return
        if len(route) > horizon:
            return
        for (dr, dc), step in zip(MOVES, STEPS):
            rr, cc = r + dr, c + dc
            if 0 <= rr < h and 0 <= cc < w and (allowed is None or allowed[rr, cc]):
                walk(route + [(rr, cc)], acc + (0.5 * (cost[r, c] + cost[rr, cc]) + LW) * step)

    walk([start], 0.0)
    z = sum(weights)
    return -math.log(z), sum(wt * v for wt, v in zip(weights, visits)) / z


def test_straight_corridor_exact_cost_and_visitation():
    cost = torch.tensor([[[0.2, 0.4, 0.1, 0.3, 0.0]]], dtype=torch.float64)
    start, goal = _flat([(0, 0)], 5), _flat([(0, 4)], 5)
    # 4 backups admit only the straight route: V is its planner cost, every cell visited once
    v = soft_values(edge_costs(cost, 2.0, LW), goal, 4)
    route_cost = sum(0.5 * (a + b) + LW for a, b in zip(cost[0, 0, :-1].tolist(), cost[0, 0, 1:].tolist()))
    assert float(v[0, 0, 0]) == pytest.approx(2.0 * route_cost, rel=1e-12)
    d = expected_visitation(cost, start, goal, beta=2.0, length_weight=LW, iterations=4)
    assert d[0, 0].tolist() == pytest.approx([0.5, 1.0, 1.0, 1.0, 0.5])
    assert float(d.sum()) == pytest.approx(4.0)  # the route's length in cells


def test_corridor_with_one_turn_back_known_soft_policy():
    # 1x3 corridor, 4 backups: routes 0-1-2 (2 steps) and 0-1-0-1-2 (4 steps), uniform cost 0
    q = 3.0 * LW  # beta * step cost
    cost = torch.zeros(1, 1, 3, dtype=torch.float64)
    v = soft_values(edge_costs(cost, 3.0, LW), _flat([(0, 2)], 3), 4)
    assert float(v[0, 0, 0]) == pytest.approx(-math.log(math.exp(-2 * q) + math.exp(-4 * q)), rel=1e-12)
    p_back = math.exp(-4 * q) / (math.exp(-2 * q) + math.exp(-4 * q))
    d = expected_visitation(cost, _flat([(0, 0)], 3), _flat([(0, 2)], 3), beta=3.0, length_weight=LW, iterations=4)
    assert d[0, 0].tolist() == pytest.approx([0.5 + p_back, 1.0 + p_back, 0.5])
    assert float(d.sum()) == pytest.approx(2.0 + 2.0 * p_back)  # the expected route length


@pytest.mark.parametrize("restricted", [False, True])
def test_soft_values_and_visitation_match_route_enumeration(restricted):
    rng = np.random.default_rng(3)
    cost = rng.uniform(0.0, 1.0, (3, 3))
    allowed = np.ones((3, 3), bool)
    if restricted:
        allowed[1, 1] = allowed[0, 2] = False
    start, goal, beta, horizon = (0, 0), (2, 2), 1.5, 4
    v_ref, d_ref = _enumerate(cost, start, goal, beta, horizon, allowed if restricted else None)
    c = torch.from_numpy(cost)[None]
    al = torch.from_numpy(allowed)[None] if restricted else None
    v = soft_values(edge_costs(c, beta, LW), _flat([goal], 3), horizon, al)
    assert float(v[0, 0, 0]) == pytest.approx(v_ref, rel=1e-10)
    d = expected_visitation(c, _flat([start], 3), _flat([goal], 3), beta=beta, length_weight=LW,
                            iterations=horizon, allowed=al)
    np.testing.assert_allclose(d[0].numpy(), d_ref, rtol=1e-9, atol=1e-12)


def test_high_beta_soft_value_is_the_planners_optimal_cost():
    rng = np.random.default_rng(0)
    cost = rng.uniform(0.0, 0.9, (6, 7))
    route = astar(cost, (0, 0), (5, 6), length_weight=LW)
    beta = 400.0
    v = soft_values(edge_costs(torch.from_numpy(cost)[None], beta, LW), _flat([(5, 6)], 7), 30)
    # softmin <= min and the gap is at most log(#routes) / beta
    assert float(v[0, 0, 0]) / beta == pytest.approx(route.cost, abs=0.02)
    assert float(v[0, 0, 0]) / beta <= route.cost + 1e-9


def _detour_world(h: int = 7, w: int = 11):
    """A straight line start->goal and a demonstrated detour over the top row band."""
    cells = [(3, 0), (2, 1), (1, 2)] + [(1, c) for c in range(3, w - 2)] + [(2, w - 2), (3, w - 1)]
    demo = torch.zeros(1, h, w, dtype=torch.bool)
    for r, c in cells:
        demo[0, r, c] = True
    return demo, (3, 0), (3, w - 1)


def test_gradient_is_beta_times_demonstrated_minus_expected_visitation():
    demo, s, g = _detour_world()
    w = demo.shape[-1]
    start, goal = _flat([s], w), _flat([g], w)
    cost = torch.full(demo.shape, 0.5, dtype=torch.float64, requires_grad=True)
    beta, n = 10.0, 20
    maxent_irl_nll(cost, start, goal, demo, beta=beta, length_weight=LW, iterations=n).sum().backward()
    mu = expected_visitation(cost, start, goal, beta=beta, length_weight=LW, iterations=n, allowed=demo)
    ed = expected_visitation(cost, start, goal, beta=beta, length_weight=LW, iterations=n)
    np.testing.assert_allclose(cost.grad.numpy(), beta * (mu - ed).numpy(), rtol=1e-9, atol=1e-12)
    # a descent step lowers the cost of the demonstrated cells between the ends, raises it elsewhere
    inner = demo.clone()
    inner[0, s[0], s[1]] = inner[0, g[0], g[1]] = False
    assert (cost.grad[inner] > 0).all()
    assert (cost.grad[~demo] <= 0).all() and float(cost.grad[~demo].min()) < -0.01


def test_short_optimisation_learns_the_detour():
    demo, s, g = _detour_world()
    h, w = demo.shape[-2:]
    logit = torch.zeros(1, 1, h, w, requires_grad=True)
    batch = {
        "traj_mask": demo[:, None].float(),
        "start": torch.from_numpy(gaussian_heatmap((h, w), s))[None, None],
        "goal": torch.from_numpy(gaussian_heatmap((h, w), g))[None, None],
    }
    opt = torch.optim.Adam([logit], lr=0.3)
    first = None
    for _ in range(20):
        loss = maxent_irl_term(torch.sigmoid(logit), batch, beta=10.0, length_weight=LW, corridor_radius=0)
        first = float(loss.detach()) if first is None else first
        opt.zero_grad()
        loss.backward()
        opt.step()
    t = torch.sigmoid(logit).detach()[0, 0]
    straight = t[3, 3 : w - 3]
    assert float(loss.detach()) < 0.2 * first
    assert float(t[1, 3 : w - 3].mean()) > float(straight.mean()) + 0.3
    # the planner on the learned cost now takes the detour
    route = astar((1.0 - t).numpy().astype(np.float64), s, g, length_weight=LW)
    assert all(demo[0, r, c] for r, c in route.cells.tolist())


def _batch(h: int, w: int, chains: list[list[tuple[int, int]]]) -> dict[str, torch.Tensor]:
    n = len(chains)
    mask, start, goal = torch.zeros(n, 1, h, w), torch.zeros(n, 1, h, w), torch.zeros(n, 1, h, w)
    for i, chain in enumerate(chains):
        if chain:
            for r, c in chain:
                mask[i, 0, r, c] = 1.0
            start[i, 0] = torch.from_numpy(gaussian_heatmap((h, w), chain[0]))
            goal[i, 0] = torch.from_numpy(gaussian_heatmap((h, w), chain[-1]))
    return {"traj_mask": mask, "start": start, "goal": goal}


def test_term_skips_crops_without_a_demonstration_and_stays_finite():
    h, w = 6, 6
    line = [(2, c) for c in range(6)]
    batch = _batch(h, w, [line, []])
    trav = torch.rand(2, 1, h, w, generator=torch.Generator().manual_seed(0)).requires_grad_(True)
    kw = {"beta": 20.0, "length_weight": LW, "corridor_radius": 1}
    both = maxent_irl_term(trav, batch, **kw)
    alone = maxent_irl_term(trav[:1], {k: v[:1] for k, v in batch.items()}, **kw)
    assert float(both.detach()) == pytest.approx(float(alone.detach()), rel=1e-6) and float(both.detach()) > 0
    both.backward()
    assert torch.isfinite(trav.grad).all() and float(trav.grad[1].abs().sum()) == 0.0
    empty = _batch(h, w, [[], []])
    zero = maxent_irl_term(trav, empty, **kw)
    assert float(zero.detach()) == 0.0 and zero.requires_grad


def test_term_saturated_map_and_winding_demonstration_stay_finite():
    h, w = 8, 8
    snake = [(r, c) for r in range(0, 8, 2) for c in (range(8) if r % 4 == 0 else range(7, -1, -1))]
    snake = [p for i, p in enumerate(snake)]
    links = []
    for a, b in zip(snake, snake[1:]):  # join the rows through the odd row between them
        links.append(a)
        if a[0] != b[0]:
            links.append((a[0] + 1, a[1]))
    links.append(snake[-1])
    assert len(links) > 2 * 8  # longer than the crop's diagonal: the backups must stretch
    trav = torch.zeros(1, 1, h, w)
    for r, c in links:
        trav[0, 0, r, c] = 1.0  # T exactly 0 and 1: cost 1 off the demonstration, 0 on it
    trav.requires_grad_(True)
    out = maxent_irl_term(trav, _batch(h, w, [links]), beta=20.0, length_weight=LW, corridor_radius=0)
    assert math.isfinite(float(out.detach())) and float(out.detach()) < BIG
    out.backward()
    assert torch.isfinite(trav.grad).all()


def test_travloss_irl_objective_total_and_terms():
    h, w = 6, 6
    batch = _batch(h, w, [[(3, c) for c in range(6)]])
    batch["lidar"] = torch.zeros(1, 8, h, w)
    batch["traj_agg"] = batch["traj_mask"].clone()
    out = {"traversability": torch.full((1, 1, h, w), 0.6), "path_logits": torch.zeros(1, 1, h, w)}
    loss = TravLoss(objective="maxent_irl", prior=0.2)
    terms = loss(out, batch, epoch=0.0)  # alpha = 0: only the IRL term counts
    assert loss.weights.path == loss.weights.mass == loss.weights.tv == 0.0 and loss.weights.irl == 1.0
    assert float(terms["total"]) == pytest.approx(float(terms["irl"]), rel=1e-6) and float(terms["irl"]) > 0
    assert "irl" not in TravLoss(prior=0.2)(out, batch)


def test_term_leaves_out_a_corridor_that_does_not_join_its_ends():
    h, w = 5, 9
    line = [(2, c) for c in range(9)]
    broken = [p for p in line if p[1] != 4]
    trav = torch.full((2, 1, h, w), 0.7, requires_grad=True)
    kw = {"beta": 20.0, "length_weight": LW, "corridor_radius": 0}
    both = maxent_irl_term(trav, _batch(h, w, [line, broken]), **kw)
    alone = maxent_irl_term(trav[:1], _batch(h, w, [line]), **kw)
    assert float(both.detach()) == pytest.approx(float(alone.detach()), rel=1e-6)
