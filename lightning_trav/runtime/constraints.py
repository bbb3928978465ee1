"""Hard constraints from evidence: the one definition of where the planner's cost is lethal or unknown.

A sigmoid never reaches the lethal threshold, so lethality cannot come from the learned T. It
comes from what the sensors and the map show: OSM water (except where a mapped way crosses it:
bridges, culverts, fords), slope above a limit, height steps (walls, banks, pits: negative
obstacles) between neighbouring cells, and optionally cells without LiDAR, which are *unknown*
(Nav2 255), not lethal. Training-time evaluation, the benchmark and the robot all build the
planner's cost with :func:`constrained_cost`, and the thresholds travel in the checkpoint and the
ONNX metadata (``Constraints.to_dict``) so the robot applies exactly the ones the model was
evaluated with. Torch-free (numpy + scipy).

The slope and step checks are off by default: a prepared scene's ``height`` is the mean of all
LiDAR returns and ``slope`` the normal of a plane fitted to them, canopy and shrubs included, so
on the synthetic world (``benchmarks/bench_constraints.py``) a 30 degree slope limit makes 29 % of
driven cells lethal and a 0.5 m step limit 44 %. They suit scenes whose height is bare ground.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields

import numpy as np
from scipy.ndimage import binary_dilation, maximum_filter, minimum_filter

from lightning_trav import InputError
from lightning_trav.planning.costs import LETHAL

LETHAL_COST = LETHAL  # what a lethal cell costs: the planners' default ``lethal`` (planning/costs.py)
UNKNOWN_POLICIES = ("free", "unknown", "lethal")
WAY_MASKS = ("osm_road", "osm_track", "osm_path")


@dataclass(frozen=True)
class Constraints:
    """Thresholds of the evidence-based lethal mask (each check can be switched off)."""

    water: bool = True  # OSM water polygons/lines are lethal
    water_crossings: bool = True  # ... except cells where a mapped road/track/path crosses them
    max_slope_deg: float | None = None  # slope = arccos(n_z) above this is lethal; None: off
    max_step_m: float | None = None  # height range over a cell's 3x3 neighbourhood above this; None: off
    no_lidar: str = "free"  # cells without LiDAR: "free" (cost as predicted), "unknown" (NaN) or "lethal"
    dilate_cells: int = 0  # grow the lethal mask by this many cells (robot footprint margin)

    def __post_init__(self) -> None:
        if self.no_lidar not in UNKNOWN_POLICIES:
            raise InputError(f"constraints.no_lidar: '{self.no_lidar}' is not one of {list(UNKNOWN_POLICIES)}")
        for name in ("max_slope_deg", "max_step_m"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise InputError(f"constraints.{name}: {v} must be a positive number or null")
        if self.dilate_cells < 0:
            raise InputError(f"constraints.dilate_cells: {self.dilate_cells} must be >= 0")

    def to_dict(self) -> dict:
        """JSON-able thresholds (what checkpoints and ONNX metadata store)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping | None, source: str = "constraints") -> Constraints:
        """Thresholds from a stored dict; unknown keys are an error, missing keys take defaults."""
        if d is None:
            return cls()
        names = {f.name for f in fields(cls)}
        bad = sorted(set(d) - names)
        if bad:
            raise InputError(f"{source}: unknown constraint keys {bad} (known: {sorted(names)})")
        return cls(**dict(d))


@dataclass
class ConstraintMasks:
    """Boolean (H, W) masks on the LiDAR grid: impassable cells and cells of unknown cost."""

    lethal: np.ndarray
    unknown: np.ndarray


def close_diagonal_gaps(mask: np.ndarray) -> np.ndarray:
    """``mask`` plus one cell of every 2x2 block whose set cells touch only diagonally.

    The planner moves diagonally between two cells that share a corner, so an 8-connected
    line (a thin stream burned at an angle) would not stop it; with the added cells every line
    is 4-connected and no move crosses it.
    """
    m = np.array(mask, dtype=bool, copy=True)
    a, b, c, d = m[:-1, :-1], m[:-1, 1:], m[1:, :-1], m[1:, 1:]
    gap1 = a & d & ~b & ~c  # set on the main diagonal only: add the upper-right cell
    gap2 = b & c & ~a & ~d  # on the anti-diagonal only: add the upper-left cell
    m[:-1, 1:] |= gap1
    m[:-1, :-1] |= gap2
    return m


def constraint_masks(rasters: Mapping[str, np.ndarray], c: Constraints = Constraints()) -> ConstraintMasks:
    """Lethal and unknown masks from a scene's rasters (``height``, ``slope``, ``valid``, ``osm_*``).

    ``height`` is in metres with NaN where there is no LiDAR, ``slope`` in radians. The step test
    only compares cells that both hold LiDAR, so the edge of the data is not a wall. Every
    lethal region is closed against diagonal moves (:func:`close_diagonal_gaps`), except across
    the cells of a mapped way over water.
    """
    valid = np.asarray(rasters["valid"]).astype(bool)
    lethal = np.zeros(valid.shape, dtype=bool)
    if c.max_slope_deg is not None:
        slope = np.asarray(rasters["slope"], dtype=np.float64)
        lethal |= valid & np.isfinite(slope) & (np.degrees(slope) > c.max_slope_deg)
    if c.max_step_m is not None:
        h = np.asarray(rasters["height"], dtype=np.float64)
        ok = valid & np.isfinite(h)
        hi = maximum_filter(np.where(ok, h, -np.inf), size=3, mode="nearest")
        lo = minimum_filter(np.where(ok, h, np.inf), size=3, mode="nearest")
        lethal |= ok & (((hi - h) > c.max_step_m) | ((h - lo) > c.max_step_m))
    if c.no_lidar == "lethal":
        lethal |= ~valid
    lethal = close_diagonal_gaps(lethal)
    if c.water and "osm_water" in rasters:
        water = close_diagonal_gaps(np.asarray(rasters["osm_water"]) > 0)
        if c.water_crossings:
            # OSM draws a stream line straight through the culvert or bridge a way crosses it on
            for way in WAY_MASKS:
                if way in rasters:
                    water &= ~(np.asarray(rasters[way]) > 0)
        lethal |= water
    if c.dilate_cells > 0 and lethal.any():
        lethal = binary_dilation(lethal, iterations=c.dilate_cells)
    unknown = ~valid & ~lethal if c.no_lidar == "unknown" else np.zeros_like(valid)
    return ConstraintMasks(lethal=lethal, unknown=unknown)


def apply_masks(cost: np.ndarray, m: ConstraintMasks) -> np.ndarray:
    """A copy of ``cost`` with ``m.lethal`` cells at LETHAL_COST and ``m.unknown`` cells NaN.

    Float64 stays float64 (a T of 1e-8 must not round to a lethal 1.0); anything else is float32.
    """
    cost = np.asarray(cost)
    out = np.array(cost, dtype=np.float64 if cost.dtype == np.float64 else np.float32, copy=True)
    if out.shape != m.lethal.shape:
        raise InputError(f"costmap shape {out.shape} differs from the scene rasters {m.lethal.shape}")
    out[m.lethal] = LETHAL_COST
    out[m.unknown] = np.nan
    return out


def cost_from_traversability(trav: np.ndarray) -> np.ndarray:
    """C = 1 - T as float64 in [0, 1] (a T of 1e-8 stays below lethal instead of rounding to 1)."""
    return np.clip(1.0 - np.asarray(trav, dtype=np.float64), 0.0, 1.0)


def learned_planner_cost(
    trav: np.ndarray, rasters: Mapping[str, np.ndarray], c: Constraints = Constraints()
) -> np.ndarray:
    """The planner's cost of a learned map: 1 - T under the hard constraints (benchmark and robot alike)."""
    return constrained_cost(cost_from_traversability(trav), rasters, c)


def constrained_cost(
    cost: np.ndarray, rasters: Mapping[str, np.ndarray], c: Constraints = Constraints()
) -> np.ndarray:
    """The planner's cost: ``cost`` (e.g. 1 - T) with evidence-lethal cells at 1.0 and unknown ones NaN."""
    return apply_masks(cost, constraint_masks(rasters, c))


OFF = "off"  # a limit flag's value that switches its check off (None means: flag not given)


def _limit(text: str) -> float | str:
    if text.strip().lower() in (OFF, "none", "null"):
        return OFF
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number or 'off'") from None


def add_constraint_args(p: argparse.ArgumentParser, defaults_from: str = "the defaults") -> None:
    """The constraint flags (docs/constraints.md); unset flags keep ``defaults_from``'s values."""
    g = p.add_argument_group("hard constraints", f"lethal/unknown cells from evidence (unset: {defaults_from})")
    g.add_argument("--water", dest="c_water", action=argparse.BooleanOptionalAction, default=None,
                   help="OSM water is lethal")
    g.add_argument("--water-crossings", dest="c_water_crossings", action=argparse.BooleanOptionalAction,
                   default=None, help="mapped ways across OSM water stay passable (bridges, culverts)")
    g.add_argument("--max-slope-deg", dest="c_max_slope_deg", type=_limit, default=None, metavar="DEG|off",
                   help="slope above this is lethal")
    g.add_argument("--max-step-m", dest="c_max_step_m", type=_limit, default=None, metavar="M|off",
                   help="height step to a neighbour above this is lethal")
    g.add_argument("--no-lidar", dest="c_no_lidar", choices=UNKNOWN_POLICIES, default=None,
                   help="cells without LiDAR: free (predicted cost), unknown (Nav2 255) or lethal")
    g.add_argument("--dilate-cells", dest="c_dilate_cells", type=int, default=None, metavar="N",
                   help="grow the lethal mask by N cells (robot footprint)")
    g.add_argument("--no-constraints", dest="c_off", action="store_true",
                   help="switch every constraint off (the planner sees the raw cost); other flags apply over it")


NO_CONSTRAINTS = Constraints(water=False, max_slope_deg=None, max_step_m=None, no_lidar="free", dilate_cells=0)


def constraints_from_args(args: argparse.Namespace, base: Constraints = Constraints()) -> Constraints:
    """``base`` with the flags of :func:`add_constraint_args` that were given applied over it."""
    if getattr(args, "c_off", False):
        base = NO_CONSTRAINTS
    given = {}
    for f in fields(Constraints):
        v = getattr(args, f"c_{f.name}", None)
        if v is not None:
            given[f.name] = None if v == OFF else v
    return Constraints(**{**base.to_dict(), **given})
