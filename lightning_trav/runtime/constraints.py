"""Hard constraints from evidence: the one definition of where the planner's cost is lethal or unknown.

A sigmoid never reaches the lethal threshold, so lethality cannot come from the learned T. It
comes from what the sensors and the map show: OSM water (except where a mapped way crosses it:
bridges, culverts, fords), water seen in the LiDAR (``water_evidence``), ground slope above a
limit, ground steps (walls, banks, pits: negative obstacles) between neighbouring cells, and
optionally cells without LiDAR, which are *unknown* (Nav2 255), not lethal. Training-time
evaluation, the benchmark and the robot all build the planner's cost with
:func:`constrained_cost`, and the thresholds travel in the checkpoint and the ONNX metadata
(``Constraints.to_dict``) so the robot applies exactly the ones the model was evaluated with.
Torch-free (numpy + scipy).

Slope and steps are measured on the scene's ground model (``terrain="ground"``: ``ground_slope``,
``ground_step``, from the DTM ``prepare`` fits to the ground returns). A scene prepared before the
ground model lacks those rasters: the check is then skipped with a warning naming the scene and
the raster. ``terrain="returns"`` keeps the old path, on ``height`` (the mean of all returns) and
``slope`` (a plane fitted to them, canopy included): on the synthetic world a 30 degree limit
there makes 29 % of driven cells lethal, so it suits only scenes whose returns are bare ground.
Thresholds recorded before the ground model (no ``terrain`` key) keep meaning the returns path.
"""

from __future__ import annotations

import argparse
import logging
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields

import numpy as np
from scipy.ndimage import binary_dilation, maximum_filter, minimum_filter

from lightning_trav import InputError
from lightning_trav.planning.costs import LETHAL
from lightning_trav.runtime.calibration import Calibration

LETHAL_COST = LETHAL  # what a lethal cell costs: the planners' default ``lethal`` (planning/costs.py)
UNKNOWN_POLICIES = ("free", "unknown", "lethal")
TERRAIN_SOURCES = ("ground", "returns")  # slope/step on the ground model, or on all LiDAR returns
WAY_MASKS = ("osm_road", "osm_track", "osm_path")
# What each terrain source reads for the slope and the step checks (prepared-scene raster names).
SLOPE_RASTER = {"ground": "ground_slope", "returns": "slope"}
STEP_RASTER = {"ground": "ground_step", "returns": "height"}  # ground_step is already the step
WATER_EVIDENCE = "water_evidence"
# Values of the keys added with the ground model, for a complete record made before them (every
# key of RECORDED_BEFORE_GROUND, none of these): what its thresholds meant when they were recorded
# (slope/step on all returns, no LiDAR water). A partial dict (a config overlay) takes the defaults.
LEGACY_VALUES = {"terrain": "returns", "water_evidence_min": None}
RECORDED_BEFORE_GROUND = frozenset({"water", "water_crossings", "max_slope_deg", "max_step_m", "no_lidar",
                                    "dilate_cells"})
log = logging.getLogger(__name__)
_warned: set[tuple[str, str]] = set()  # (scene, raster) pairs already warned about


@dataclass(frozen=True)
class Constraints:
    """Thresholds of the evidence-based lethal mask (each check can be switched off)."""

    water: bool = True  # OSM water polygons/lines are lethal
    water_crossings: bool = True  # ... except cells where a mapped road/track/path crosses them
    # Defaults measured on the synthetic training world (benchmarks/bench_constraints.py, docs/constraints.md):
    # the grid row catching most truly lethal cells with <= 3 % of queries blocked and <= 2 % of
    # driven cells wrongly made lethal.
    water_evidence_min: float | None = 0.3  # LiDAR water_evidence at or above this is lethal; None: off
    max_slope_deg: float | None = 25.0  # slope (radians raster, compared in degrees) above this is lethal; None: off
    max_step_m: float | None = 1.5  # height step to an 8-neighbour above this is lethal; None: off
    terrain: str = "ground"  # slope/step on the ground model ("ground") or on all returns ("returns")
    no_lidar: str = "free"  # cells without LiDAR: "free" (cost as predicted), "unknown" (NaN) or "lethal"
    dilate_cells: int = 0  # grow the lethal mask by this many cells (robot footprint margin)

    def __post_init__(self) -> None:
        if self.no_lidar not in UNKNOWN_POLICIES:
            raise InputError(f"constraints.no_lidar: '{self.no_lidar}' is not one of {list(UNKNOWN_POLICIES)}")
        if self.terrain not in TERRAIN_SOURCES:
            raise InputError(f"constraints.terrain: '{self.terrain}' is not one of {list(TERRAIN_SOURCES)}")
        v = self.water_evidence_min
        if v is not None and not (isinstance(v, (int, float)) and 0.0 < v <= 1.0):
            raise InputError(f"constraints.water_evidence_min: {v} must be in (0, 1] or null")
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
        """Thresholds from a stored dict; unknown keys are an error.

        Missing keys take the defaults, except in a complete record made before the ground
        model (``to_dict`` of then: every key but ``LEGACY_VALUES``'), which meant slope/step on all
        returns and no LiDAR water and keeps meaning that. None or {} (nothing recorded) is the defaults.
        """
        if not d:
            return cls()
        names = {f.name for f in fields(cls)}
        bad = sorted(set(d) - names)
        if bad:
            raise InputError(f"{source}: unknown constraint keys {bad} (known: {sorted(names)})")
        legacy = set(d) == RECORDED_BEFORE_GROUND
        return cls(**{**(LEGACY_VALUES if legacy else {}), **dict(d)})

    def needs(self) -> list[str]:
        """The prepared-scene rasters these thresholds read (besides ``valid`` and the OSM masks)."""
        out = []
        if self.max_slope_deg is not None:
            out.append(SLOPE_RASTER[self.terrain])
        if self.max_step_m is not None:
            out.append(STEP_RASTER[self.terrain])
        if self.water and self.water_evidence_min is not None:
            out.append(WATER_EVIDENCE)
        return out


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


def missing_rasters(rasters: Mapping[str, np.ndarray], c: Constraints) -> list[str]:
    """The rasters ``c`` reads that ``rasters`` lacks (a scene prepared before the ground model)."""
    return [name for name in c.needs() if name not in rasters]


def _warn_missing(source: str, name: str) -> None:
    """One warning per scene and raster: the check that needs it is skipped there."""
    if (source, name) in _warned:
        return
    _warned.add((source, name))
    hint = "set constraints terrain: returns (--terrain returns) for all returns" if name.startswith("ground_") else ""
    log.warning("%s: no %s.tif (scene prepared before the ground model): its constraint is skipped; "
                "rerun `prepare`%s", source, name, f", or {hint}" if hint else "")


def step_exceeds(h: np.ndarray, ok: np.ndarray, limit: float) -> np.ndarray:
    """Cells of ``ok`` whose height differs from an ``ok`` 8-neighbour by more than ``limit``."""
    hi = maximum_filter(np.where(ok, h, -np.inf), size=3, mode="nearest")
    lo = minimum_filter(np.where(ok, h, np.inf), size=3, mode="nearest")
    return ok & (((hi - h) > limit) | ((h - lo) > limit))


def constraint_masks(
    rasters: Mapping[str, np.ndarray], c: Constraints = Constraints(), source: str = "scene"
) -> ConstraintMasks:
    """Lethal and unknown masks from a scene's rasters (``valid``, ``osm_*`` and what ``c.needs()``).

    Heights are in metres with NaN where there is no LiDAR, slopes in radians. The step test
    only compares cells that both hold LiDAR, so the edge of the data is not a wall (the
    ground model's ``ground_step`` is that test's difference already). A check whose raster the
    scene lacks is skipped with one warning naming ``source`` (the scene) and the raster. Every
    lethal region is closed against diagonal moves (:func:`close_diagonal_gaps`), except across
    the cells of a mapped way over water.
    """
    for name in missing_rasters(rasters, c):
        _warn_missing(source, name)
    valid = np.asarray(rasters["valid"]).astype(bool)
    lethal = np.zeros(valid.shape, dtype=bool)
    slope_name, step_name = SLOPE_RASTER[c.terrain], STEP_RASTER[c.terrain]
    if c.max_slope_deg is not None and slope_name in rasters:
        slope = np.asarray(rasters[slope_name], dtype=np.float64)
        lethal |= valid & np.isfinite(slope) & (np.degrees(slope) > c.max_slope_deg)
    if c.max_step_m is not None and step_name in rasters:
        h = np.asarray(rasters[step_name], dtype=np.float64)
        ok = valid & np.isfinite(h)
        if c.terrain == "ground":
            lethal |= ok & (h > c.max_step_m)
        else:
            lethal |= step_exceeds(h, ok, c.max_step_m)
    if c.no_lidar == "lethal":
        lethal |= ~valid
    lethal = close_diagonal_gaps(lethal)
    if c.water and ("osm_water" in rasters or (c.water_evidence_min is not None and WATER_EVIDENCE in rasters)):
        water = np.zeros(valid.shape, dtype=bool)
        if "osm_water" in rasters:
            water |= np.asarray(rasters["osm_water"]) > 0
        if c.water_evidence_min is not None and WATER_EVIDENCE in rasters:
            ev = np.asarray(rasters[WATER_EVIDENCE], dtype=np.float64)
            water |= valid & np.isfinite(ev) & (ev >= c.water_evidence_min)
        water = close_diagonal_gaps(water)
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


def cost_from_traversability(trav: np.ndarray, calibration: Calibration | None = None) -> np.ndarray:
    """The planner's cost of a learned T before the constraints: float64 in [0, 1].

    C = 1 - T (a T of 1e-8 stays below lethal instead of rounding to 1), then the model's
    ``calibration`` (``runtime/calibration.py``: C = (1 - T)^gamma; None: the identity). The one
    T-to-cost map of the benchmark, onboard, replan and the ROS 2 node.
    """
    cost = np.clip(1.0 - np.asarray(trav, dtype=np.float64), 0.0, 1.0)
    return cost if calibration is None else calibration.apply(cost)


def learned_planner_cost(
    trav: np.ndarray, rasters: Mapping[str, np.ndarray], c: Constraints = Constraints(), source: str = "scene",
    calibration: Calibration | None = None,
) -> np.ndarray:
    """The planner's cost of a learned map: calibrated 1 - T under the hard constraints (benchmark and robot alike)."""
    return constrained_cost(cost_from_traversability(trav, calibration), rasters, c, source)


def constrained_cost(
    cost: np.ndarray, rasters: Mapping[str, np.ndarray], c: Constraints = Constraints(), source: str = "scene"
) -> np.ndarray:
    """The planner's cost: ``cost`` (e.g. 1 - T) with evidence-lethal cells at 1.0 and unknown ones NaN."""
    return apply_masks(cost, constraint_masks(rasters, c, source))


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
    g.add_argument("--water-evidence-min", dest="c_water_evidence_min", type=_limit, default=None,
                   metavar="X|off", help="LiDAR water evidence (0..1) at or above this is lethal")
    g.add_argument("--max-slope-deg", dest="c_max_slope_deg", type=_limit, default=None, metavar="DEG|off",
                   help="slope above this is lethal")
    g.add_argument("--max-step-m", dest="c_max_step_m", type=_limit, default=None, metavar="M|off",
                   help="height step to a neighbour above this is lethal")
    g.add_argument("--terrain", dest="c_terrain", choices=TERRAIN_SOURCES, default=None,
                   help="slope and steps on the ground model (ground) or on all LiDAR returns (returns: old scenes)")
    g.add_argument("--no-lidar", dest="c_no_lidar", choices=UNKNOWN_POLICIES, default=None,
                   help="cells without LiDAR: free (predicted cost), unknown (Nav2 255) or lethal")
    g.add_argument("--dilate-cells", dest="c_dilate_cells", type=int, default=None, metavar="N",
                   help="grow the lethal mask by N cells (robot footprint)")
    g.add_argument("--no-constraints", dest="c_off", action="store_true",
                   help="switch every constraint off (the planner sees the raw cost); other flags apply over it")


NO_CONSTRAINTS = Constraints(water=False, water_evidence_min=None, max_slope_deg=None, max_step_m=None,
                             no_lidar="free", dilate_cells=0)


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
