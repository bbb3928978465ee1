"""Tuning a learned map's T-to-cost calibration on training drives, as the geometric weights are tuned.

A small grid of (gamma, length_weight) (``runtime/calibration.py`` says why these two) is scored
by the geometric sweep's own loop (:func:`lightning_trav.benchmark.baselines.route_scores`): per
candidate, the optimal route (K = 1, the one the robot drives) of every capped training query
under the hard constraints, scored by the benchmark protocol's d_F; the candidate with the
smallest mean wins. The identity (gamma 1 at the planner's default length weight) is the first
candidate, so a flat score keeps it.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from lightning_trav import InputError
from lightning_trav.benchmark.baselines import UNREACHABLE_PENALTY_M, SiteTrajectories, route_scores
from lightning_trav.planning import PlannerSettings
from lightning_trav.runtime.calibration import Calibration
from lightning_trav.runtime.constraints import cost_from_traversability

# The grid: gamma spreads (> 1) or compresses (< 1) the expensive end of 1 - T; length weights
# around the planner's default 0.05 (smaller: cost matters more against length; larger: less).
GAMMAS = (1.0, 0.5, 0.75, 1.5, 2.0, 3.0)
LENGTH_WEIGHTS = (0.05, 0.01, 0.02, 0.1, 0.2, 0.5)
# Drives the tuning plans on (36 candidates: a 30-drive cap, the geometric sweep's for 126, was
# too noisy here: on the route_quality training world it chose (0.5, 0.5) at 47.4 m, which scores
# 54.6 m on all 116 drives, where (0.5, 0.1) wins at 45.2 m).
MAX_DRIVES = 200


def calibration_grid(gammas: Sequence[float], length_weights: Sequence[float],
                     default_length_weight: float) -> list[tuple[float, float]]:
    """Every (gamma, length_weight) pair, the identity (1, default) first, then in the given orders."""
    for name, vals, ok in (("--gammas", gammas, lambda v: v > 0), ("--length-weights", length_weights,
                                                                   lambda v: v >= 0)):
        if not vals:
            raise InputError(f"{name}: give at least one value")
        bad = [v for v in vals if not (np.isfinite(v) and ok(v))]
        if bad:
            raise InputError(f"{name}: {bad[0]} is not {'> 0' if name == '--gammas' else '>= 0'}")
    identity = (1.0, float(default_length_weight))
    pairs = [(float(g), float(w)) for g, w in itertools.product(gammas, length_weights)]
    return [identity, *[p for p in dict.fromkeys(pairs) if p != identity]]


@dataclass
class CalibrationTuning:
    """Outcome of one tuning: the chosen calibration and the mean d_F@1 of every candidate."""

    calibration: Calibration
    grid: list[tuple[float, float]]  # (gamma, length_weight), the identity first
    scores: np.ndarray  # (M,) mean d_F@1 (m) over the tuning drives some candidate plans
    n_trajectories: int  # drives scored
    n_unplannable: int = 0  # drives no candidate plans (endpoint on a lethal cell...): left out of the means

    def table(self) -> str:
        """The grid's mean d_F@1 as a Markdown table (rows gamma, columns length weight)."""
        gammas = sorted({g for g, _ in self.grid})
        weights = sorted({w for _, w in self.grid})
        at = {p: s for p, s in zip(self.grid, self.scores)}
        lines = ["| gamma \\ length weight | " + " | ".join(f"{w:g}" for w in weights) + " |",
                 "|---|" + "---|" * len(weights)]
        for g in gammas:
            cells = [f"{at[(g, w)]:.2f}" if (g, w) in at else "-" for w in weights]
            lines.append(f"| {g:g} | " + " | ".join(cells) + " |")
        return "\n".join(lines)


def tune_calibration(
    data: list[SiteTrajectories], settings: PlannerSettings, *, gammas: Sequence[float] = GAMMAS,
    length_weights: Sequence[float] = LENGTH_WEIGHTS, tune_k: int = 1, tuned_on: str = "",
    progress: bool = False,
) -> CalibrationTuning:
    """The (gamma, length_weight) of the grid minimising mean d_F@1 over ``data``'s drives.

    Args:
        data: per scene, ``features`` = the model's T as (1, H, W), with the queries and the
            constraint masks the scored map carries (``SiteTrajectories``).
        settings: the planner settings besides the length weight (snap radius, lethal).
        gammas: exponents of the grid (:func:`calibration_grid`).
        length_weights: length weights of the grid.
        tune_k: routes per query (1: the robot's route).
        tuned_on: what ``data`` is, for the record.
        progress: a progress bar.
    """
    n_traj = sum(len(d.trajectories) for d in data)
    if n_traj == 0:
        raise InputError(f"{tuned_on or 'calibration'}: no goal-directed training drives to calibrate on")
    grid = calibration_grid(gammas, length_weights, settings.length_weight)
    cals = [Calibration(gamma=g, length_weight=w) for g, w in grid]
    full = route_scores(lambda i, d: cost_from_traversability(d.features[0], cals[i]), len(grid), data,
                        lambda i: cals[i].settings(settings), tune_k, progress, desc="calibrate")
    # A drive no candidate plans says nothing about them; its penalty would only offset every mean.
    dead = np.all(full >= UNREACHABLE_PENALTY_M, axis=0)
    if dead.all():
        raise InputError(f"{tuned_on or 'calibration'}: no candidate plans any of the {n_traj} drives")
    scores = full[:, ~dead].mean(axis=1)
    best = int(np.argmin(scores))  # ties keep the first: the identity, then grid order
    g, w = grid[best]
    n = int((~dead).sum())
    cal = Calibration(gamma=g, length_weight=w, tuned_on=tuned_on, n_trajectories=n,
                      mean_d_frechet_m=float(scores[best]), identity_d_frechet_m=float(scores[0]))
    return CalibrationTuning(cal, grid, scores, n, int(dead.sum()))
