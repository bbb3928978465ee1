"""Hard constraints from evidence: the one definition of where the planner's cost is lethal or unknown.

A sigmoid never reaches the lethal threshold, so lethality cannot come from the learned T. It
comes from what the sensors and the map show: OSM water, slope above a limit, height steps
(walls, banks, pits: negative obstacles) between neighbouring cells, and optionally cells
without LiDAR, which are *unknown* (Nav2 255), not lethal. Training-time evaluation, the
benchmark and the robot all build the planner's cost with :func:`constrained_cost`, and the
thresholds travel in the checkpoint and the ONNX metadata (``Constraints.to_dict``) so the robot
applies exactly the ones the model was evaluated with. Torch-free (numpy + scipy).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields

import numpy as np
from scipy.ndimage import binary_dilation, maximum_filter, minimum_filter

from lightning_trav import InputError

LETHAL_COST = 1.0  # the planners' default ``lethal``: cost at or above it is impassable
UNKNOWN_POLICIES = ("free", "unknown", "lethal")


@dataclass(frozen=True)
class Constraints:
    """Thresholds of the evidence-based lethal mask (each check can be switched off)."""

    water: bool = True  # OSM water polygons/lines are lethal
    max_slope_deg: float | None = 30.0  # slope = arccos(n_z) above this is lethal; None: off
    max_step_m: float | None = 0.5  # height range over a cell's 3x3 neighbourhood above this; None: off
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


def constraint_masks(rasters: Mapping[str, np.ndarray], c: Constraints = Constraints()) -> ConstraintMasks:
    """Lethal and unknown masks from a scene's rasters (``height``, ``slope``, ``valid``, ``osm_water``).

    ``height`` is in metres with NaN where there is no LiDAR, ``slope`` in radians. The step test
    only compares cells that both hold LiDAR, so the edge of the data is not a wall.
    """
    valid = np.asarray(rasters["valid"]).astype(bool)
    lethal = np.zeros(valid.shape, dtype=bool)
    if c.water and "osm_water" in rasters:
        lethal |= np.asarray(rasters["osm_water"]) > 0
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
    if c.dilate_cells > 0 and lethal.any():
        lethal = binary_dilation(lethal, iterations=c.dilate_cells)
    unknown = ~valid & ~lethal if c.no_lidar == "unknown" else np.zeros_like(valid)
    return ConstraintMasks(lethal=lethal, unknown=unknown)


def constrained_cost(
    cost: np.ndarray, rasters: Mapping[str, np.ndarray], c: Constraints = Constraints()
) -> np.ndarray:
    """The planner's cost: ``cost`` (e.g. 1 - T) with evidence-lethal cells at 1.0 and unknown ones NaN."""
    m = constraint_masks(rasters, c)
    out = np.array(cost, dtype=np.float32, copy=True)
    if out.shape != m.lethal.shape:
        raise InputError(f"costmap shape {out.shape} differs from the scene rasters {m.lethal.shape}")
    out[m.lethal] = np.float32(LETHAL_COST)
    out[m.unknown] = np.float32(np.nan)
    return out
