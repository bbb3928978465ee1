"""Typed loss options: the variant presets, the objective and every key of ``TravLoss``.

``LossOptions`` is what ``TravTask(loss=...)`` takes, so LightningCLI validates each key and
value and ``--print_config`` lists them all. Checkpoints keep it as a plain dict
(``LossOptions.to_dict``), and ``LossOptions.from_value`` reads that dict back (also the
older, partial dicts: missing keys take their defaults).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any, Literal

from lightning_trav.priors import HEIGHT_QUANTILE, HEIGHT_SIGMA, SLOPE_SIGMA

Variant = Literal["A", "B", "C", "D", "E"]
Objective = Literal["nnpu", "maxent_irl"]
OBJECTIVES: tuple[str, ...] = ("nnpu", "maxent_irl")
CORRIDOR_TERMS = ("path", "mass", "tv")


@dataclass(frozen=True)
class LossWeights:
    """Weights of the loss terms (defaults: the full loss D with the paper's nnPU objective)."""

    path: float = 1.0
    mass: float = 0.01
    tv: float = 0.02
    track: float = 0.2
    traj: float = 0.1
    intensity: float = 0.05
    slope: float = 0.02
    height: float = 0.02
    irl: float = 0.0


_FULL = LossWeights()
VARIANTS: dict[str, LossWeights] = {
    "A": replace(_FULL, track=0.0, traj=0.0, intensity=0.0, slope=0.0, height=0.0),
    "B": replace(_FULL, intensity=0.0, slope=0.0, height=0.0),
    "C": replace(_FULL, track=0.0, traj=0.0),
    "D": _FULL,
    "E": _FULL,
}


@dataclass(frozen=True)
class WeightOverrides:
    """Single weights that replace the preset's (null: the preset's value for the variant/objective)."""

    path: float | None = None
    mass: float | None = None
    tv: float | None = None
    track: float | None = None
    traj: float | None = None
    intensity: float | None = None
    slope: float | None = None
    height: float | None = None
    irl: float | None = None


def preset_weights(variant: str, objective: str = "nnpu") -> LossWeights:
    """The variant's weights; ``maxent_irl`` swaps the nnPU corridor terms for the IRL term."""
    w = VARIANTS[variant]
    if objective == "maxent_irl":
        return replace(w, **dict.fromkeys(CORRIDOR_TERMS, 0.0), irl=1.0)
    return w


@dataclass(frozen=True)
class LossOptions:
    """Every option of ``TravLoss``.

    Attributes:
        variant: ablation preset of the anchor/prior terms, A-E (see ``lightning_trav.losses``).
        objective: the route term: the paper's nnPU on the path head, or MaxEnt inverse RL on T.
        weights: single weights replacing the preset's.
        prior: corridor share pi for nnPU, or None to estimate it from the training split.
        corridor_radius: nnPU positives: cells within this many cells of the trajectory.
        warmup_epochs: epochs of the linear ramp of the anchor/prior terms.
        slope_sigma, height_sigma, height_quantile: widths of the LiDAR priors (``priors``).
        prior_momentum: running-mean momentum of pi when it is not fixed.
        irl_beta: MaxEnt inverse temperature in nats per unit of planner cost (1 - T + length weight).
        irl_length_weight: the planner's per-cell length cost (``planning.path_cost``) in the IRL routes.
        irl_corridor_radius: routes within this many cells of the trajectory count as demonstrated.
        irl_iterations: soft value-iteration backups; None: the crop's diagonal (or the
            trajectory's cell count, when longer).
    """

    variant: Variant = "D"
    objective: Objective = "nnpu"
    weights: WeightOverrides = field(default_factory=WeightOverrides)
    prior: float | None = None
    corridor_radius: int = 5
    warmup_epochs: float = 3.0
    slope_sigma: float = SLOPE_SIGMA
    height_sigma: float = HEIGHT_SIGMA
    height_quantile: float = HEIGHT_QUANTILE
    prior_momentum: float = 0.99
    irl_beta: float = 20.0
    irl_length_weight: float = 0.05
    irl_corridor_radius: int = 1
    irl_iterations: int | None = None

    def __post_init__(self) -> None:
        """Normalise the variant's case, read a weights dict and check every value's range."""
        object.__setattr__(self, "variant", str(self.variant).upper())
        if isinstance(self.weights, dict):
            known = {f.name for f in fields(WeightOverrides)}
            bad = sorted(set(self.weights) - known)
            if bad:
                raise ValueError(f"unknown loss weight(s) {bad}; known: {sorted(known)}")
            object.__setattr__(self, "weights", WeightOverrides(**self.weights))
        if self.variant not in VARIANTS:
            raise ValueError(f"loss variant must be one of {sorted(VARIANTS)}, got {self.variant!r}")
        if self.objective not in OBJECTIVES:
            raise ValueError(f"loss objective must be one of {list(OBJECTIVES)}, got {self.objective!r}")
        if self.prior is not None and not 0.0 < self.prior < 1.0:
            raise ValueError(f"loss prior (corridor share pi) must be in (0, 1), got {self.prior}")
        checks = {
            "corridor_radius": self.corridor_radius >= 0,
            "irl_corridor_radius": self.irl_corridor_radius >= 0,
            "irl_beta": self.irl_beta > 0,
            "irl_length_weight": self.irl_length_weight >= 0,
            "irl_iterations": self.irl_iterations is None or self.irl_iterations >= 1,
            "prior_momentum": 0.0 <= self.prior_momentum < 1.0,
        }
        bad = [k for k, ok in checks.items() if not ok]
        if bad:
            raise ValueError(f"loss {bad[0]} out of range: {getattr(self, bad[0])}")

    @property
    def resolved_weights(self) -> LossWeights:
        """The preset for the variant and objective with the overrides applied."""
        given = {k: float(v) for k, v in asdict(self.weights).items() if v is not None}
        return replace(preset_weights(self.variant, self.objective), **given)

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (primitives only): what a checkpoint's hyperparameters hold."""
        return asdict(self)

    @classmethod
    def from_value(cls, value: LossOptions | dict[str, Any] | None) -> LossOptions:
        """Options from themselves, a (possibly partial) dict such as a checkpoint's, or None."""
        if value is None:
            return cls()
        if isinstance(value, cls):
            return value
        if not isinstance(value, dict):
            raise TypeError(f"loss options must be a mapping, got {type(value).__name__}")
        known = {f.name for f in fields(cls)}
        bad = sorted(set(value) - known)
        if bad:
            raise TypeError(f"unknown loss option(s) {bad}; known: {sorted(known)}")
        kwargs = dict(value)
        if kwargs.get("weights") is None:
            kwargs.pop("weights", None)
        return cls(**kwargs)
