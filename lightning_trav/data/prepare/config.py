"""Options of a `prepare` run (``PrepareConfig``), their checks, and a scene's input fingerprint."""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

from lightning_trav import InputError
from lightning_trav.data.ground.model import DEFAULT_FOOTPRINT_M
from lightning_trav.data.prepare.sites import DEFAULT_SITE_RADIUS_KM
from lightning_trav.data.raw.lidar import MIN_POINTS_PER_CELL
from lightning_trav.data.raw.lidar_raster import MIN_CELL_POINTS

MODALITIES = ("lidar", "imagery", "osm", "traces")
MIN_IMAGERY_COVER = 0.75  # share of the LiDAR extent the imagery must cover (the scene is cropped to it)
# Largest raster (LiDAR cells, or imagery pixels) a scene may need: ~64 M cells is ~2 GB of
# float rasters; beyond it a typo (--g-res 1e-3) or stray far-away points would allocate
# hundreds of GB before failing.
MAX_SCENE_CELLS = 64_000_000
# options that do not change a scene's contents
_NOT_IN_FINGERPRINT = ("require", "max_cells", "sites_file", "site_radius_km")


@dataclass
class PrepareConfig:
    """Options of one `prepare` run (CLI flags)."""

    require: tuple[str, ...] = MODALITIES
    lidar_crs: str | None = None
    g_res: float | None = None  # None: from the point density
    min_points: int = MIN_POINTS_PER_CELL  # G_res rule: expected points per cell
    min_cell_points: int = MIN_CELL_POINTS  # a cell with fewer points is invalid
    img_res: float | None = None  # None: the source's ground resolution
    min_imagery_cover: float = MIN_IMAGERY_COVER
    seed: int = 0
    trace_filter: dict = field(default_factory=dict)  # TraceFilterConfig overrides
    max_cells: int = MAX_SCENE_CELLS  # largest scene raster (cells or imagery pixels)
    sites_file: Path | None = None  # stem -> site (data/prepare/sites.py); None: cluster the scene centres
    site_radius_km: float = DEFAULT_SITE_RADIUS_KM
    ground_footprint_m: float = DEFAULT_FOOTPRINT_M  # baseline of ground_slope (the vehicle's footprint)


def _finite_positive(value: float | None, flag: str) -> None:
    if value is not None and not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise InputError(f"{flag}: must be a positive finite number, got {value}")


def _check_trace_filter(overrides: dict) -> None:
    """InputError for an unknown TraceFilterConfig key or a value of the wrong type."""
    from lightning_trav.data.raw.trace_filter import TraceFilterConfig

    fields = {f.name: f for f in dataclasses.fields(TraceFilterConfig)}
    for key, value in overrides.items():
        if key not in fields:
            raise InputError(f"--trace-filter: unknown key {key!r} (choose from {', '.join(fields)})")
        default = fields[key].default
        if isinstance(default, str):
            ok = isinstance(value, str)
        elif isinstance(default, int):
            ok = isinstance(value, int) and not isinstance(value, bool)
        else:
            ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
        if not ok:
            want = type(default).__name__ if not isinstance(default, float) else "finite number"
            raise InputError(f"--trace-filter: {key}={value!r} is not a {want}")


def validate_config(cfg: PrepareConfig) -> None:
    """InputError naming the option for a value no scene could be built with."""
    bad = [m for m in cfg.require if m not in MODALITIES]
    if bad:
        raise InputError(f"--require: unknown modality {bad[0]!r} (choose from {', '.join(MODALITIES)})")
    _finite_positive(cfg.g_res, "--g-res")
    _finite_positive(cfg.img_res, "--img-res")
    _finite_positive(cfg.site_radius_km, "--site-radius-km")
    _finite_positive(cfg.ground_footprint_m, "--ground-footprint")
    for flag, v in (("--min-points", cfg.min_points), ("--min-cell-points", cfg.min_cell_points),
                    ("--max-cells", cfg.max_cells)):
        if v < 1:
            raise InputError(f"{flag}: must be >= 1, got {v}")
    if not (math.isfinite(cfg.min_imagery_cover) and 0.0 <= cfg.min_imagery_cover <= 1.0):
        raise InputError(f"--min-imagery-cover: must be in [0, 1], got {cfg.min_imagery_cover}")
    _check_trace_filter(cfg.trace_filter)


def scene_fingerprint(sources: dict[str, list[Path]], cfg: PrepareConfig) -> dict:
    """What a scene was built from: each input file's name, size and mtime, and the options."""
    inputs = {}
    for mod, paths in sorted(sources.items()):
        inputs[mod] = []
        for q in sorted(paths):
            st = Path(q).stat()
            inputs[mod].append([Path(q).name, st.st_size, st.st_mtime_ns])
    options = {k: v for k, v in asdict(cfg).items() if k not in _NOT_IN_FINGERPRINT}
    return json.loads(json.dumps({"inputs": inputs, "options": options}, sort_keys=True))

