"""Channel order of the model inputs, shared by training, export and deploy (no torch)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from lightning_trav import InputError

# Per-scene GeoTIFFs that `prepare` writes on the LiDAR grid (file stem -> meaning).
LIDAR_RASTERS = ("height", "slope", "inv_intensity")
OSM_MASKS = ("osm_road", "osm_track", "osm_path", "osm_water")
# The ground model `prepare` writes beside them (data/ground/model.py; float32, NaN beyond the survey);
# scenes prepared before it lack these files and still load.
GROUND_RASTERS = ("dtm", "chm", "canopy_cover", "ground_slope", "ground_step", "ground_roughness", "water_evidence")
GROUND_MASK = "dtm_filled"  # uint8 1 where the cell had no ground return and dtm is interpolated
# The LiDAR/OSM stack fed to the LiDAR stream, in this order.
LIDAR_CHANNELS = (*LIDAR_RASTERS, *OSM_MASKS, "valid")
N_LIDAR_CHANNELS = len(LIDAR_CHANNELS)
# A model may take ground rasters as extra channels after these (the loss's priors read the
# default channels by position, so they always come first, in this order).
OPTIONAL_CHANNELS = GROUND_RASTERS
RELATIVE_HEIGHTS = ("height", "dtm")  # taken relative to the scene's height_offset
RGB_FILE = "rgb"
VALID_FILE = "valid"


def check_lidar_channels(channels: Sequence[str], source: str = "lidar_channels") -> tuple[str, ...]:
    """``channels`` as a tuple if a model can take them: LIDAR_CHANNELS, then distinct ground rasters."""
    ch = tuple(channels)
    extra = ch[len(LIDAR_CHANNELS):]
    if ch[: len(LIDAR_CHANNELS)] != LIDAR_CHANNELS:
        raise InputError(f"{source}: {list(ch)} must begin with the default channels {list(LIDAR_CHANNELS)}")
    bad = [c for c in extra if c not in OPTIONAL_CHANNELS]
    if bad or len(set(extra)) != len(extra):
        raise InputError(f"{source}: extra channels {list(extra)} must be distinct ground rasters "
                         f"{list(OPTIONAL_CHANNELS)}")
    return ch


def stack_rasters(channels: Sequence[str] = LIDAR_CHANNELS) -> tuple[str, ...]:
    """The scene rasters :func:`build_lidar_stack` reads for ``channels`` (``valid`` always)."""
    return tuple(dict.fromkeys([*channels, VALID_FILE]))


def missing_channels(available: Sequence[str], channels: Sequence[str], source: str) -> None:
    """InputError naming the scene ``source`` and the first raster of ``channels`` it lacks."""
    for name in stack_rasters(channels):
        if name not in available:
            hint = " (prepared before the ground model: rerun `prepare`)" if name in GROUND_RASTERS else ""
            raise InputError(f"{source}: no {name}.tif, which the model's LiDAR channel '{name}' needs{hint}")


def build_lidar_stack(
    rasters: Mapping[str, np.ndarray], height_offset: float, channels: Sequence[str] = LIDAR_CHANNELS,
    source: str = "scene",
) -> np.ndarray:
    """Stack the scene rasters as float32 (C, H, W) in ``channels`` order (default LIDAR_CHANNELS).

    Heights (``height``, ``dtm``) are taken relative to ``height_offset`` (the scene's median
    valid height, stored in meta.json) so that every crop or tile of one scene sees the same
    values; invalid or NaN cells of the LiDAR rasters are 0 and flagged by the ``valid``
    channel, never left as NaN. A scene lacking a raster of ``channels`` is an InputError naming
    ``source`` and the raster.
    """
    missing_channels(list(rasters), channels, source)
    valid = np.asarray(rasters["valid"]).astype(bool)
    out = []
    for name in channels:
        if name == "valid":
            out.append(valid.astype(np.float32))
            continue
        a = np.asarray(rasters[name], dtype=np.float32)
        if name in RELATIVE_HEIGHTS:
            a = a - np.float32(height_offset)
        if name in LIDAR_RASTERS or name in GROUND_RASTERS:
            a = np.where(valid & np.isfinite(a), a, np.float32(0.0))
        out.append(a.astype(np.float32, copy=False))
    return np.stack(out, axis=0)


def rgb_to_float(rgb: np.ndarray) -> np.ndarray:
    """uint8 (3, H, W) imagery -> float32 in [0, 1]; the model normalises internally."""
    return rgb.astype(np.float32) / np.float32(255.0)
