"""What ``fit`` tells its user: the split it trains on, and the checkpoint it selected.

At the start of fit: which scenes (and sites) are train / val / test, with counts. At the end:
the selected checkpoint (the first ModelCheckpoint's best, by its monitored value) and that
value, and its file name written to ``<checkpoints>/best.txt`` (atomically, at every epoch end
and at the end): the one record of the selection that ``make demo`` and scripts read, so they
plan and export with the selected checkpoint, not ``last.ckpt``.
"""

from __future__ import annotations

import math
import sys
from collections import Counter
from pathlib import Path

from lightning.pytorch import Callback, LightningModule, Trainer

from lightning_trav.geo.raster_io import atomic_path

BEST_NAME = "best.txt"
SHOWN_IDS = 12  # scene ids listed per split; the rest are counted


def split_lines(splits: dict[str, list[str]], sites: dict[str, str], root: str, fallback_val: bool) -> list[str]:
    """The split as lines: counts, then per split its scene ids (and scenes per site)."""
    counts = ", ".join(f"{name} {len(ids)}" for name, ids in splits.items())
    lines = [f"split of {root}: {counts} scenes"]
    for name, ids in splits.items():
        shown = ", ".join(ids[:SHOWN_IDS]) + (f" +{len(ids) - SHOWN_IDS} more" if len(ids) > SHOWN_IDS else "")
        per_site = Counter(sites.get(s) for s in ids if sites.get(s))
        site_text = f"  (sites: {', '.join(f'{s} {n}' for s, n in sorted(per_site.items()))})" if per_site else ""
        lines.append(f"  {name + ':':<6} {shown or '-'}{site_text}")
    if fallback_val:
        lines.append("  no validation scenes: validating on fixed windows of the training scenes")
    return lines


def selection_line(best_path: str, monitor: str | None, score, mode: str) -> str:
    """``selected checkpoint: PATH (monitor V, mode)``, or why there is none."""
    if not best_path:
        return f"no checkpoint selected (nothing monitored {monitor or '-'} yet)"
    value = float(score) if score is not None else math.nan
    return f"selected checkpoint: {best_path} ({monitor} {value:.4g}, {mode} over the validations)"


def write_best(folder: Path, best_path: str) -> Path:
    """``folder/best.txt``: the selected checkpoint's file name (one line), written atomically."""
    path = Path(folder) / BEST_NAME
    with atomic_path(path) as tmp:
        tmp.write_text(Path(best_path).name + "\n")
    return path


class FitSummary(Callback):
    """Prints the split at the start of fit and the selected checkpoint at the end; keeps best.txt (rank 0)."""

    def on_fit_start(self, trainer: Trainer, pl_module: LightningModule) -> None:
        """The split the datamodule trains, validates and tests on."""
        dm = trainer.datamodule
        if not trainer.is_global_zero or dm is None or not hasattr(dm, "splits"):
            return
        from lightning_trav.data.training.splits import scene_entries

        splits = dm.splits()
        sites = {e["id"]: e["site"] for e in scene_entries(dm.scenes_root) if e.get("site")}
        for line in split_lines(splits, sites, str(dm.scenes_root), fallback_val=not splits.get("val")):
            print(line, file=sys.stderr)

    def on_train_epoch_end(self, trainer: Trainer, pl_module: LightningModule) -> None:
        """Keep best.txt current, so an interrupted fit still names its selection."""
        self._record(trainer)

    def on_fit_end(self, trainer: Trainer, pl_module: LightningModule) -> None:
        """The selected checkpoint and its monitored value."""
        cb = self._record(trainer)
        if cb is None or not trainer.is_global_zero:
            return
        print(selection_line(cb.best_model_path, cb.monitor, cb.best_model_score, cb.mode), file=sys.stderr)
        if cb.best_model_path:
            print(f"  recorded in {Path(cb.dirpath) / BEST_NAME}; last: {cb.last_model_path or '-'}", file=sys.stderr)

    @staticmethod
    def _record(trainer: Trainer):
        cb = trainer.checkpoint_callback
        if cb is None or not getattr(cb, "dirpath", None):
            return None
        if trainer.is_global_zero and cb.best_model_path:
            write_best(Path(cb.dirpath), cb.best_model_path)
        return cb
