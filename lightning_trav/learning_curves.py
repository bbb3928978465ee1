"""``learning_curves.csv`` and ``learning_curves.png`` beside the checkpoints, whatever the logger.

The default logger is wandb offline, which cannot be looked at without an account or its
terminal UI; these two files can. One row per validation: the epoch, the step, the mean of each
``train_*`` value logged over the steps since the previous validation, and every ``val_*``
value (each loss term, ``val_loss``, the route metrics ``val_dfrechet_m`` / ``_k_m`` / ``_se_m``
and, on synthetic scenes, the agreement with the true cost ``val_truth_*``). A fresh fit's
sanity check, run over the whole validation set (``trainer.num_sanity_val_steps: -1``), is the
row at initialisation: epoch -1, step 0, the untrained model's values. Both files are rewritten
atomically at every validation end and at the end of fit; a resumed fit keeps the rows of its
earlier epochs (the initialisation row included) and adds none at its own start.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

from lightning.pytorch import Callback, LightningModule, Trainer

from lightning_trav.geo.raster_io import atomic_path
from lightning_trav.plotting import pyplot, save_png

CSV_NAME = "learning_curves.csv"
PNG_NAME = "learning_curves.png"
STAGES = ("train_", "val_")
COLORS = {"train": "tab:blue", "val": "tab:orange"}  # the same in every panel, val-only ones too
INIT_EPOCH = -1  # the row before the first optimiser step
ERROR_BARS = {"val_dfrechet_m": "val_dfrechet_se_m"}  # column -> its standard error, drawn as error bars


def run_folder(trainer: Trainer) -> Path:
    """Where a fit's checkpoints go (the first ModelCheckpoint's folder), else ``default_root_dir``."""
    cb = trainer.checkpoint_callback
    folder = getattr(cb, "dirpath", None) if cb is not None else None
    return Path(folder or trainer.default_root_dir)


def _scalar(v) -> float | None:
    try:
        x = float(v)
    except (TypeError, ValueError, RuntimeError):  # tensors of more than one value
        return None
    return x if math.isfinite(x) else None


def read_rows(path: Path) -> list[dict[str, float]]:
    """Rows of a learning_curves.csv (empty fields dropped); none if the file is missing."""
    if not path.exists():
        return []
    rows = []
    for r in csv.DictReader(path.open()):
        rows.append({k: float(v) for k, v in r.items() if k and v not in (None, "")})
    return rows


def columns(rows: list[dict[str, float]]) -> list[str]:
    """epoch, step, then the train_* and val_* names in sorted order."""
    keys = {k for r in rows for k in r} - {"epoch", "step"}
    return ["epoch", "step", *sorted(k for k in keys if k.startswith("train_")),
            *sorted(k for k in keys if not k.startswith("train_"))]


def write_csv(path: Path, rows: list[dict[str, float]]) -> Path:
    """The rows as CSV, atomically (missing values empty)."""
    cols = columns(rows)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (int(r[k]) if k in ("epoch", "step") else f"{r[k]:.6g}") if k in r else "" for k in cols})
    with atomic_path(path) as tmp:
        tmp.write_text(buf.getvalue())
    return path


def panels(rows: list[dict[str, float]]) -> dict[str, list[str]]:
    """Metric name without its stage (``loss_path``, ``dfrechet_m``) -> the columns holding it (train, val)."""
    out: dict[str, list[str]] = {}
    for col in columns(rows)[2:]:
        if col in ERROR_BARS.values():  # drawn on its metric's panel
            continue
        stage = next((s for s in STAGES if col.startswith(s)), "")
        out.setdefault(col[len(stage):], []).append(col)
    # the total loss and the checkpoint's route metric first, then the loss terms and the rest
    first = [k for k in ("loss", "dfrechet_m") if k in out]
    return {k: out[k] for k in [*first, *sorted(k for k in out if k not in first)]}


def plot(path: Path, rows: list[dict[str, float]]) -> Path:
    """One panel per metric, train and val against the epoch; written atomically."""
    plt = pyplot()
    groups = panels(rows)
    ncol = min(4, max(1, len(groups)))
    nrow = max(1, math.ceil(len(groups) / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(3.6 * ncol, 2.8 * nrow), squeeze=False)
    for ax in axes.flat[len(groups):]:
        ax.axis("off")
    for ax, (name, cols) in zip(axes.flat, groups.items()):
        for col in cols:
            pts = [(r["epoch"], r[col], r.get(ERROR_BARS.get(col, ""), 0.0)) for r in rows if col in r]
            if pts:
                stage = col.split("_", 1)[0]
                x, y, err = zip(*pts)
                ax.errorbar(x, y, yerr=err if any(err) else None, marker="o", ms=3, capsize=2, label=stage,
                            color=COLORS.get(stage))
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("epoch", fontsize=8)
        ax.xaxis.get_major_locator().set_params(integer=True)
        ax.tick_params(labelsize=7)
        ax.legend(fontsize=7)
    fig.suptitle("learning curves (train: mean over the epoch's steps; val: per validation, epoch -1 at "
                 "initialisation; error bars: s.e. over the drives)", fontsize=10)
    fig.tight_layout()
    return save_png(fig, path)


class LearningCurves(Callback):
    """Records the logged train/val metrics per validation and writes them as CSV and PNG (rank 0)."""

    def __init__(self) -> None:
        self.rows: list[dict[str, float]] = []
        self._sums: dict = {}  # name -> sum of the logged values (tensors stay on their device)
        self._counts: dict[str, int] = {}

    def on_fit_start(self, trainer: Trainer, pl_module: LightningModule) -> None:
        """No rows yet: a fresh fit's come from its sanity check on, a resumed fit's are read at train start."""
        self.rows, self._sums, self._counts = [], {}, {}

    def on_train_start(self, trainer: Trainer, pl_module: LightningModule) -> None:
        """A resumed fit starts from the rows its earlier steps wrote (the step is restored by now)."""
        if trainer.ckpt_path is not None:
            done = trainer.global_step
            self.rows = [r for r in read_rows(run_folder(trainer) / CSV_NAME) if r.get("step", 0) <= done]

    def on_train_batch_end(self, trainer: Trainer, pl_module: LightningModule, outputs, batch, batch_idx) -> None:
        """Add this step's logged train values to the running means (on the device: no sync per step)."""
        for k, v in trainer.callback_metrics.items():
            if k.startswith("train_") and getattr(v, "numel", lambda: 1)() == 1:
                v = v.detach().float() if hasattr(v, "detach") else float(v)
                self._sums[k] = self._sums[k] + v if k in self._sums else v
                self._counts[k] = self._counts.get(k, 0) + 1

    def on_validation_end(self, trainer: Trainer, pl_module: LightningModule) -> None:
        """One row: the train means since the last validation and this validation's values."""
        if trainer.sanity_checking:
            if trainer.ckpt_path is not None:  # a resumed fit's rows hold its initialisation already
                return
            row = {"epoch": float(INIT_EPOCH), "step": 0.0}
        else:
            row = self._take_train_means(trainer)
        for k, v in trainer.callback_metrics.items():
            x = _scalar(v) if k.startswith("val_") else None
            if x is not None:
                row[k] = x
        self.rows.append(row)
        self._write(trainer)

    def on_fit_end(self, trainer: Trainer, pl_module: LightningModule) -> None:
        """Steps trained after the last validation become a row of their own."""
        if self._counts:
            self.rows.append(self._take_train_means(trainer))
        self._write(trainer)

    def _take_train_means(self, trainer: Trainer) -> dict[str, float]:
        row = {"epoch": float(trainer.current_epoch), "step": float(trainer.global_step)}
        for k, total in self._sums.items():
            x = _scalar(total)
            if x is not None:
                row[k] = x / self._counts[k]
        self._sums, self._counts = {}, {}
        return row

    def _write(self, trainer: Trainer) -> None:
        if not trainer.is_global_zero or not self.rows:
            return
        folder = run_folder(trainer)
        write_csv(folder / CSV_NAME, self.rows)
        plot(folder / PNG_NAME, self.rows)
