"""Deep maximum-entropy inverse RL on the planner's grid (Ziebart et al. 2008; Wulfmeier et al. 2016/2017).

The demonstrator is modelled as a soft-optimal planner: a route ``xi`` from start to goal has
probability ``exp(-beta * cost(xi)) / Z`` with ``cost`` the planner's own objective
(``planning.path_cost``): per 8-connected step u->v, ``(0.5 * (c_u + c_v) + length_weight) * step``,
step 1 or sqrt(2), c = 1 - T. Using the planner's cost (rather than -log T) means the map is
trained for the objective it is planned on; ``beta`` (nats per unit of planner cost) sets how
sharply the bounded cost can prefer one route over another.

Soft value iteration computes the soft cost-to-go ``V(s) = -log sum_{routes s->goal} exp(-beta cost)``
over routes of at most ``iterations`` steps (the goal absorbs), in log space (log-sum-exp), batched
over crops. The demonstration is a set of cells (a crop's trajectory mask, optionally dilated to
a corridor), not an ordered path, so its likelihood is that of the routes staying inside it:

    nll = V_corridor(start) - V(start) = -log P(route inside the demonstration corridor) >= 0.

The backward pass (``_SoftValueIteration``) gives the MaxEnt gradient exactly,
d nll / d c(s) = beta * (mu_D(s) - E[D](s)), with E[D] the expected visitation of the
soft-optimal routes from the start and mu_D that of the routes restricted to the corridor (the
demonstration's own cells when it is a simple chain); a cell's visitation counts half of the
length of each step into and out of it, so the visitation of a route sums to its length in cells.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from lightning_trav.priors import corridor_mask

# 8-connected moves (drow, dcol) and their lengths in cells, as in planning.grid_search.
MOVES = ((-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1))
STEPS = tuple(math.hypot(dr, dc) for dr, dc in MOVES)
# Cost-to-go of cells that cannot reach the goal: finite, so log-sum-exp and its gradient stay
# NaN-free (exp(-BIG) underflows to an exact 0), and far above any reachable value.
BIG = 1e6
# Backups stop early once no value moved by more than CONVERGED nats in a backup (checked every
# CHECK_EVERY backups): a factor exp(1e-4) on a route's probability.
CONVERGED = 1e-4
CHECK_EVERY = 4


def default_iterations(height: int, width: int) -> int:
    """Backups for a crop: its diagonal in cells, enough for any straight route across it."""
    return int(math.ceil(math.sqrt(2.0) * max(height, width)))


def edge_costs(cost: torch.Tensor, beta: float, length_weight: float) -> torch.Tensor:
    """(8, N, H, W) beta * planner cost of the step from each cell of ``cost`` (N, H, W) along each move."""
    h, w = cost.shape[-2:]
    cp = F.pad(cost, (1, 1, 1, 1))  # off-grid neighbours are never reached (their value is BIG)
    out = [
        beta * (0.5 * (cost + cp[:, 1 + dr : 1 + dr + h, 1 + dc : 1 + dc + w]) + length_weight) * step
        for (dr, dc), step in zip(MOVES, STEPS)
    ]
    return torch.stack(out, 0)


class _Padded:
    """An (N, H, W) field inside a border of BIG, with a view of it shifted by each move."""

    def __init__(self, like: torch.Tensor) -> None:
        """Buffer for fields shaped like ``like`` (..., N, H, W)."""
        n, h, w = like.shape[-3:]
        self.full = like.new_full((n, h + 2, w + 2), BIG)
        self.inner = self.full[:, 1:-1, 1:-1]
        self.shifted = [self.full[:, 1 + dr : 1 + dr + h, 1 + dc : 1 + dc + w] for dr, dc in MOVES]


class _Backup:
    """Reusable buffers for q(a, s) = edge cost of move a from s + V of the cell it reaches.

    In-place work on preallocated tensors: allocating the (8, N, H, W) temporaries anew at every
    backup costs more than the arithmetic (page faults of fresh multi-megabyte blocks).
    """

    def __init__(self, edge_cost: torch.Tensor) -> None:
        """Buffers shaped like ``edge_cost`` (8, N, H, W)."""
        self.edge_cost = edge_cost
        self.q = torch.empty_like(edge_cost)
        self.v = _Padded(edge_cost)

    def neighbour_costs(self, v: torch.Tensor) -> torch.Tensor:
        """Neighbour costs q (8, N, H, W) for the values ``v`` (N, H, W); valid until the next call."""
        self.v.inner.copy_(v)
        for a, nb in enumerate(self.v.shifted):
            torch.add(self.edge_cost[a], nb, out=self.q[a])
        return self.q

    def soft_min(self, v: torch.Tensor) -> torch.Tensor:
        """-log sum_a exp(-q(a, s)): one soft Bellman backup of ``v``."""
        q = self.neighbour_costs(v)
        m = q.amin(0)
        # exponents below -80 add under e^-80 relative: clamping them keeps exp off denormals
        torch.sub(m, q, out=q).clamp_(min=-80.0).exp_()
        return m - q.sum(0).log_()

    def policy(self, v_prev: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        """pi(a|s) = exp(V(s) - q(a, s)) (8, N, H, W) of the backup v_prev -> v; valid until the next call."""
        q = self.neighbour_costs(v_prev)
        return torch.sub(v, q, out=q).clamp_(min=-80.0, max=0.0).exp_()


class _SoftValueIteration(torch.autograd.Function):
    """Soft Bellman backups with the MaxEnt backward.

    The gradient of V is propagated down the soft policy (expected edge visitation), recomputed
    per backup from the stored values, so memory holds one (N, H, W) field per backup instead of
    autograd's 8-move tensors.
    """

    @staticmethod
    def forward(ctx, edge_cost: torch.Tensor, keep: torch.Tensor, fixed: torch.Tensor, iterations: int):  # noqa: D102
        backup = _Backup(edge_cost)
        v = fixed
        values = [v]
        for k in range(1, iterations + 1):
            v = torch.where(keep, fixed, backup.soft_min(v).clamp_(max=BIG))
            values.append(v)
            # Converged (every route the horizon allows is in): the remaining backups change nothing.
            if k % CHECK_EVERY == 0 and float((v - values[-2]).abs().max()) <= CONVERGED:
                break
        ctx.save_for_backward(edge_cost, keep, *values)
        return v

    @staticmethod
    def backward(ctx, grad_v: torch.Tensor):  # noqa: D102
        edge_cost, keep, *values = ctx.saved_tensors
        backup = _Backup(edge_cost)
        d_edge = torch.zeros_like(edge_cost)
        into = _Padded(edge_cost)  # collects the flow into each cell from its neighbours
        g = grad_v
        for k in range(len(values) - 1, 0, -1):
            # Only backed-up cells depend on the inputs: not the goal, banned or unreached ones.
            g = torch.where(keep | (values[k] >= BIG), 0.0, g)
            flow = backup.policy(values[k - 1], values[k]).mul_(g)  # expected use of each move
            d_edge += flow
            into.full.zero_()
            for a, nb in enumerate(into.shifted):
                nb += flow[a]
            g = into.inner.clone()
        return d_edge, None, None, None


def soft_values(
    edge_cost: torch.Tensor, goal: torch.Tensor, iterations: int, allowed: torch.Tensor | None = None
) -> torch.Tensor:
    """(N, H, W) soft cost-to-go toward ``goal`` (N,) flat cell indices, after ``iterations`` backups.

    Fewer backups when the values have converged before (see ``CONVERGED``). ``allowed``
    (N, H, W) bool restricts routes to its cells (the goal must be inside it). Differentiable
    in ``edge_cost`` (the MaxEnt gradient, see ``_SoftValueIteration``).
    """
    _, n, h, w = edge_cost.shape
    at_goal = F.one_hot(goal, h * w).view(n, h, w).bool()
    keep = at_goal if allowed is None else at_goal | ~allowed
    fixed = torch.where(at_goal, 0.0, BIG).to(edge_cost.dtype)
    return _SoftValueIteration.apply(edge_cost, keep, fixed, int(iterations))


def expected_visitation(
    cost: torch.Tensor,
    start: torch.Tensor,
    goal: torch.Tensor,
    *,
    beta: float,
    length_weight: float,
    iterations: int,
    allowed: torch.Tensor | None = None,
) -> torch.Tensor:
    """(N, H, W) expected visitation of the soft-optimal routes start->goal: (1/beta) dV(start)/dc."""
    c = cost.detach().clone().requires_grad_(True)
    with torch.enable_grad():
        v = soft_values(edge_costs(c, beta, length_weight), goal, iterations, allowed)
        (grad,) = torch.autograd.grad(v.flatten(1).gather(1, start[:, None]).sum(), c)
    return grad / beta


def demonstration_endpoints(
    start_map: torch.Tensor, goal_map: torch.Tensor, traj: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(start, goal, valid): flat cells of the heatmaps' peaks; valid where a demonstration moves.

    A crop without a trajectory has all-zero heatmaps; one whose start is its goal has nothing
    to explain; both are left out.
    """
    s = start_map.flatten(1).max(1)
    g = goal_map.flatten(1).max(1)
    valid = (s.values > 0) & (g.values > 0) & (s.indices != g.indices) & ((traj > 0).flatten(1).sum(1) >= 2)
    return s.indices, g.indices, valid


def maxent_irl_nll(
    cost: torch.Tensor,
    start: torch.Tensor,
    goal: torch.Tensor,
    corridor: torch.Tensor,
    *,
    beta: float,
    length_weight: float,
    iterations: int,
) -> torch.Tensor:
    """(N,) -log P(soft-optimal route from start to goal stays in ``corridor``), in nats.

    Both values come from one batched soft value iteration over [free, restricted] copies.
    """
    n = cost.shape[0]
    e = edge_costs(cost, beta, length_weight)
    allowed = torch.cat([torch.ones_like(corridor, dtype=torch.bool), corridor.bool()])
    v = soft_values(torch.cat([e, e], 1), torch.cat([goal, goal]), iterations, allowed)
    at_start = v.flatten(1).gather(1, torch.cat([start, start])[:, None])[:, 0]
    return at_start[n:] - at_start[:n]


def maxent_irl_term(
    trav: torch.Tensor,
    batch: dict[str, torch.Tensor],
    *,
    beta: float,
    length_weight: float,
    corridor_radius: int,
    iterations: int | None = None,
) -> torch.Tensor:
    """Nats per demonstrated cell, pooled over the batch's crops: sum of nll / sum of mask cells.

    ``trav`` (B,1,H,W) is T; the demonstration of each crop is ``traj_mask`` with the start and
    goal at the peaks of ``batch['start']`` / ``batch['goal']``. Crops without one give 0.
    """
    traj = batch["traj_mask"].float()
    start, goal, valid = demonstration_endpoints(batch["start"], batch["goal"], traj)
    if not bool(valid.any()):
        return trav.sum() * 0.0  # keeps the graph: a step without demonstrations has zero gradient
    idx = valid.nonzero()[:, 0]
    h, w = trav.shape[-2:]
    demo = traj[idx, 0] > 0
    corridor = corridor_mask(traj[idx], corridor_radius)[:, 0] > 0
    flat = corridor.flatten(1)
    flat.scatter_(1, start[idx, None], True)  # a heatmap peak is on its trajectory; be safe anyway
    flat.scatter_(1, goal[idx, None], True)
    # The trajectory's own cells hold a route of at most (their count - 1) steps: with at least
    # that many backups the restricted value is finite, however much it winds in the crop.
    n_iter = max(iterations or default_iterations(h, w), int(demo.flatten(1).sum(1).max()))
    cost = 1.0 - trav[idx, 0].float()
    nll = maxent_irl_nll(cost, start[idx], goal[idx], corridor, beta=beta, length_weight=length_weight,
                         iterations=n_iter)
    # A corridor that does not join its ends (a broken mask) has no routes: leave it out.
    joined = nll < 0.5 * BIG
    cells = (demo.flatten(1).sum(1) * joined).sum()
    return torch.where(joined, nll, 0.0).sum() / cells.clamp_min(1)
