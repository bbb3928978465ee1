"""The calibration of a learned map's cost for the planner: C = (1 - T)^gamma, planned at a length weight.

The planner minimises, per edge, ``(mean cell cost + length_weight) x step``
(``planning/grid_search.py``), so a route depends on the cost only up to a positive scale and
offset of both terms together: an offset ``a`` on every cell is a length weight ``+ a``, and a
factor ``s`` on the cost is a length weight ``/ s``. Of a monotone map from T to cost, what moves
routes is therefore its *shape* (here the exponent gamma: > 1 spreads the expensive end and
flattens the cheap one, < 1 the reverse) and the *length weight* against it; an offset or a
contrast factor would only duplicate the length weight (and a factor > 1 would push cost past
lethal). So the calibration is the pair (gamma, length_weight), and the cost stays in [0, 1]:
(1 - T)^gamma is below 1 wherever 1 - T is, so finite T never becomes lethal here (the hard
constraints still apply on top, ``runtime/constraints.py``).

It is tuned on training drives (``lightning-trav calibrate``, ``benchmark/calibrate.py``),
stored in the checkpoint (``checkpoint["calibration"]``) and the ONNX metadata
(``ModelMeta.calibration``), and applied by :func:`lightning_trav.runtime.constraints.cost_from_traversability`,
the one T-to-cost function of the benchmark, onboard, replan and the ROS 2 node. A model without
one gets :data:`IDENTITY`: C = 1 - T at the planner's own length weight, as before calibrations
existed. Torch-free.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields, replace

import numpy as np

from lightning_trav import InputError

CHECKPOINT_KEY = "calibration"  # top-level checkpoint key (not an hparam: Lightning would pass it to __init__)


@dataclass(frozen=True)
class Calibration:
    """How a model's T becomes the planner's cost, and what it was tuned on.

    Attributes:
        gamma: exponent of C = (1 - T)^gamma (1: the plain 1 - T).
        length_weight: the planner's length term per cell for this map (None: the planner's
            default, or what the user asks for).
        tuned_on: what the tuning planned on (scenes root and split), for the record.
        n_trajectories: drives the tuning scored.
        mean_d_frechet_m: mean d_F@1 (m) of the chosen calibration on those drives.
        identity_d_frechet_m: the same for C = 1 - T at the default length weight.
    """

    gamma: float = 1.0
    length_weight: float | None = None
    tuned_on: str = ""
    n_trajectories: int = 0
    mean_d_frechet_m: float | None = None
    identity_d_frechet_m: float | None = None

    def __post_init__(self) -> None:
        g = self.gamma
        if isinstance(g, bool) or not isinstance(g, (int, float)) or not (math.isfinite(g) and g > 0):
            raise InputError(f"calibration.gamma: {g!r} must be a positive number")
        lw = self.length_weight
        if lw is not None and (isinstance(lw, bool) or not isinstance(lw, (int, float))
                               or not (math.isfinite(lw) and lw >= 0)):
            raise InputError(f"calibration.length_weight: {lw!r} must be a number >= 0 or null")

    @property
    def is_identity(self) -> bool:
        """True when it changes nothing: C = 1 - T at the planner's length weight."""
        return self.gamma == 1.0 and self.length_weight is None

    def apply(self, cost: np.ndarray) -> np.ndarray:
        """(1 - T)^gamma from ``cost`` = 1 - T in [0, 1] (float64; returned as is for gamma 1)."""
        if self.gamma == 1.0:
            return cost
        return np.power(cost, float(self.gamma))

    def planner_length_weight(self, default: float, given: float | None = None) -> float:
        """The length weight to plan this map at: ``given`` (a flag) over the calibration's over ``default``."""
        if given is not None:
            return float(given)
        return float(self.length_weight) if self.length_weight is not None else float(default)

    def settings(self, base, given: float | None = None):
        """``base`` (a ``PlannerSettings``) at :meth:`planner_length_weight` (``given``: the user's flag)."""
        return replace(base, length_weight=self.planner_length_weight(base.length_weight, given))

    def to_dict(self) -> dict:
        """JSON-able record (what checkpoints, ONNX metadata and costmap tags store); {} for the identity."""
        return {} if self == IDENTITY else asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping | None, source: str = "calibration") -> Calibration:
        """A stored record; None or {} (nothing recorded) is the identity. Unknown keys are an error."""
        if not d:
            return IDENTITY
        if not isinstance(d, Mapping):
            raise InputError(f"{source}: calibration must be a JSON object, got {type(d).__name__}")
        names = {f.name for f in fields(cls)}
        bad = sorted(set(d) - names)
        if bad:
            raise InputError(f"{source}: unknown calibration keys {bad} (known: {sorted(names)})")
        try:
            return cls(**dict(d))
        except InputError as exc:
            raise InputError(f"{source}: {exc}") from None

    def describe(self) -> str:
        """One line for logs: 'C = (1 - T)^1.5, length weight 0.1'."""
        shape = "C = 1 - T" if self.gamma == 1.0 else f"C = (1 - T)^{self.gamma:g}"
        lw = "the planner's length weight" if self.length_weight is None else f"length weight {self.length_weight:g}"
        return f"{shape}, {lw}"


IDENTITY = Calibration()
