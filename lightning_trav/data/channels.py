"""Channel order of the model inputs, shared by training, export and deploy (no torch)."""

from __future__ import annotations

import numpy as np

# Per-scene GeoTIFFs that `prepare` writes on the LiDAR grid (file stem -> meaning).
LIDAR_RASTERS = ("height", "slope", "inv_intensity")
OSM_MASKS = ("osm_road", "osm_track", "osm_path", "osm_water")
# The ground model `prepare` writes beside them (data/ground.py; float32, NaN beyond the survey);
# scenes prepared before it lack these files and still load.
GROUND_RASTERS = ("dtm", "chm", "canopy_cover", "ground_slope", "ground_step", "ground_roughness", "water_evidence")
GROUND_MASK = "dtm_filled"  # uint8 1 where the cell had no ground return and dtm is interpolated
# The LiDAR/OSM stack fed to the LiDAR stream, in this order.
LIDAR_CHANNELS = (*LIDAR_RASTERS, *OSM_MASKS, "valid")
N_LIDAR_CHANNELS = len(LIDAR_CHANNELS)
RGB_FILE = "rgb"
VALID_FILE = "valid"


def build_lidar_stack(rasters: dict[str, np.ndarray], height_offset: float) -> np.ndarray:
    """Stack the scene rasters as float32 (C, H, W) in LIDAR_CHANNELS order.

    Height is taken relative to ``height_offset`` (the scene's median valid height, stored in
    meta.json) so that every crop or tile of one scene sees the same values; invalid cells are 0
    and flagged by the ``valid`` channel, never left as NaN.
    """
    valid = rasters["valid"].astype(bool)
    out = []
    for name in LIDAR_CHANNELS:
        if name == "valid":
            out.append(valid.astype(np.float32))
            continue
        a = np.asarray(rasters[name], dtype=np.float32)
        if name == "height":
            a = a - np.float32(height_offset)
        a = np.where(valid & np.isfinite(a), a, np.float32(0.0)) if name in LIDAR_RASTERS else a
        out.append(a.astype(np.float32, copy=False))
    return np.stack(out, axis=0)


def rgb_to_float(rgb: np.ndarray) -> np.ndarray:
    """uint8 (3, H, W) imagery -> float32 in [0, 1]; the model normalises internally."""
    return rgb.astype(np.float32) / np.float32(255.0)
