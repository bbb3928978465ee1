"""Writes ``predict`` results: per-scene traversability and cost GeoTIFFs with CRS, PNG previews."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from lightning.pytorch.callbacks import BasePredictionWriter

from lightning_trav.data.scene import read_meta
from lightning_trav.geo.raster_io import atomic_path, write_geotiff
from lightning_trav.output_dirs import safe_join

T_FILE = "traversability.tif"
COST_FILE = "cost.tif"


def colorize(arr: np.ndarray, cmap: str, valid: np.ndarray | None = None) -> np.ndarray:
    """(H, W, 4) float RGBA of a [0, 1] map through a matplotlib colormap (NaN / invalid cells transparent)."""
    from matplotlib import colormaps

    a = np.asarray(arr, dtype=np.float32)
    rgba = colormaps[cmap](np.clip(np.nan_to_num(a, nan=0.0), 0.0, 1.0))
    hide = ~np.isfinite(a) if valid is None else (~np.isfinite(a) | ~valid.astype(bool))
    rgba[hide, 3] = 0.0
    return rgba


def write_preview(path: str | Path, arr: np.ndarray, cmap: str, valid: np.ndarray | None = None) -> Path:
    """PNG of a [0, 1] map through a matplotlib colormap (NaN / invalid cells transparent)."""
    from matplotlib.image import imsave

    rgba = colorize(arr, cmap, valid)
    path = Path(path)
    with atomic_path(path) as tmp:
        imsave(tmp, rgba, format="png")
    return path


def write_scene_maps(out_dir: str | Path, scene_dir: str | Path, traversability: np.ndarray) -> dict[str, Path]:
    """Write T and C = 1 - T (float32 GeoTIFFs on the scene grid) and their viridis/inferno PNGs."""
    meta = read_meta(scene_dir)
    grid = meta.scene_grid
    t = np.clip(np.asarray(traversability, dtype=np.float32), 0.0, 1.0)
    if t.shape != grid.shape:
        raise ValueError(f"{scene_dir}: prediction shape {t.shape} != scene grid {grid.shape}")
    cost = (1.0 - t).astype(np.float32)
    d = safe_join(out_dir, meta.scene_id)  # inside out_dir whatever the scene's meta.json says
    tags = {"scene_id": meta.scene_id, "source": "lightning_trav predict"}
    out = {
        "traversability": write_geotiff(d / T_FILE, t, grid, nodata=np.nan, band_names=["traversability"],
                                        tags={**tags, "meaning": "T in [0,1], 1 = easily traversable"}),
        "cost": write_geotiff(d / COST_FILE, cost, grid, nodata=np.nan, band_names=["cost"],
                              tags={**tags, "meaning": "C = 1 - T in [0,1]"}),
        "traversability_png": write_preview(d / "traversability.png", t, "viridis"),
        "cost_png": write_preview(d / "cost.png", cost, "inferno"),
    }
    return out


class TravPredictionWriter(BasePredictionWriter):
    """Callback: for each predicted scene, ``<output_dir>/<scene_id>/{traversability,cost}.{tif,png}``."""

    def __init__(self, output_dir: str | None = None) -> None:
        """``output_dir`` None: ``<trainer.default_root_dir>/predictions``."""
        super().__init__(write_interval="batch")
        self.output_dir = output_dir
        self.written: list[dict[str, Path]] = []

    def _dir(self, trainer) -> Path:
        return Path(self.output_dir) if self.output_dir else Path(trainer.default_root_dir) / "predictions"

    def write_on_batch_end(
        self, trainer, pl_module, prediction: Any, batch_indices: Sequence[int] | None, batch: Any,
        batch_idx: int, dataloader_idx: int = 0,
    ) -> None:
        """Write the scenes of one predict batch as soon as they are done (bounded memory)."""
        for item in prediction:
            self.written.append(write_scene_maps(self._dir(trainer), item["path"], item["traversability"]))
