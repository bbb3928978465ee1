"""T maps of validation scenes as images, per epoch, in whatever loggers the run has.

Viridis like the ``predict`` previews (``predict_writer.colorize``). wandb gets one
``val_traversability`` image list per epoch (``WandbLogger.log_image``), TensorBoard one image
per scene (``add_image``), and a CSV logger, which cannot hold images, PNG files under its log
folder: ``<log_dir>/maps/epoch=<NNN>_<scene>.png``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from lightning_trav.output_dirs import safe_join
from lightning_trav.predict_writer import colorize, write_preview

IMAGE_KEY = "val_traversability"
CMAP = "viridis"


def rgb_image(t: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 viridis rendering of a T map (NaN as the colormap's low end)."""
    return (colorize(t, CMAP)[..., :3] * 255.0 + 0.5).astype(np.uint8)


def log_maps(loggers: Sequence, maps: Mapping[str, np.ndarray], epoch: int, step: int) -> list[Path]:
    """Log each scene's T to every logger that can show it; the PNG files written (CSV loggers)."""
    from lightning.pytorch.loggers import CSVLogger, TensorBoardLogger, WandbLogger

    if not maps:
        return []
    written: list[Path] = []
    for lg in loggers:
        if isinstance(lg, WandbLogger):
            lg.log_image(key=IMAGE_KEY, images=[rgb_image(t) for t in maps.values()],
                         step=step, caption=[f"{sid} epoch {epoch}" for sid in maps])
        elif isinstance(lg, TensorBoardLogger):
            for sid, t in maps.items():
                lg.experiment.add_image(f"{IMAGE_KEY}/{sid}", rgb_image(t), global_step=step, dataformats="HWC")
        elif isinstance(lg, CSVLogger):
            folder = Path(lg.log_dir) / "maps"
            for sid, t in maps.items():
                # scene ids are checked at load, safe_join keeps a name from leaving the folder anyway
                written.append(write_preview(safe_join(folder, f"epoch={epoch:03d}_{sid}.png"), t, CMAP))
    return written
