"""``fit``, ``validate``, ``test``, ``predict``: LightningCLI over TravTask and TravDataModule.

Every constructor argument of TravTask, TravDataModule and the Trainer is a config key
(``--print_config`` shows them). Unset checkpoint and log folders follow
``trainer.default_root_dir``; ``fit`` holds an exclusive lock on that folder while it runs;
``--ckpt_path`` is checked before Lightning reads it. ``fit`` also prints its split and the selected
checkpoint, writes ``<checkpoints>/best.txt`` and learning curves (fit_summary.py, learning_curves.py).
Torch is imported only when a command runs.
"""

from __future__ import annotations

import contextlib
import os
import sys
from pathlib import Path
from typing import Any

from lightning_trav import InputError
from lightning_trav.cli.parsers import PROG

# Rank variables of the launchers (Lightning's DDP subprocess launcher, torchrun, SLURM).
_RANK_VARS = ("RANK", "LOCAL_RANK", "NODE_RANK", "SLURM_PROCID")

# Values of ``ckpt_path`` that Lightning resolves itself (not file paths).
_CKPT_KEYWORDS = {"best", "last", "hpc", "registry"}


def fit(argv: list[str]) -> int:
    """Train a model on prepared scenes (LightningCLI; --print_config shows every key)."""
    return run_lightning("fit", argv)


def validate(argv: list[str]) -> int:
    """Validation loss and metrics of a checkpoint on the validation scenes."""
    return run_lightning("validate", argv)


def test(argv: list[str]) -> int:
    """Test loss and metrics of a checkpoint on the test scenes."""
    return run_lightning("test", argv)


def predict(argv: list[str]) -> int:
    """Traversability and cost maps of a checkpoint on scenes, as GeoTIFF and PNG."""
    return run_lightning("predict", argv)


def run_lightning(subcommand: str, argv: list[str]) -> int:
    """Build and run LightningCLI for one subcommand (imported here: ``--help`` stays torch-free)."""
    import warnings

    from lightning.pytorch.cli import LightningCLI

    from lightning_trav.cli.precision_hint import bf16_hint
    from lightning_trav.data.training.datamodule import TravDataModule
    from lightning_trav.fit_summary import FitSummary
    from lightning_trav.learning_curves import LearningCurves
    from lightning_trav.module import TravTask
    from lightning_trav.output_dirs import LOCK_NAME, folder_lock

    # main(args) from Python (tests, scripts) under another program's sys.argv is intended.
    warnings.filterwarnings("ignore", message="LightningCLI's args parameter is intended")

    class TravCLI(LightningCLI):
        """LightningCLI with run folders from default_root_dir, a locked fit folder, a checked ckpt_path."""

        def before_instantiate_classes(self) -> None:
            cfg = self.config[self.subcommand] if self.subcommand else self.config
            fill_run_dirs(cfg)
            if self.subcommand == "fit" and not secondary_rank():  # before building: a busy folder fails at once
                trainer = cfg.get("trainer")
                root = Path((trainer.get("default_root_dir") if trainer is not None else None) or ".")
                held.enter_context(folder_lock(root / LOCK_NAME, root, "fit"))
                hint = bf16_hint(trainer.get("accelerator"), trainer.get("precision")) if trainer is not None else None
                if hint:
                    print(hint, file=sys.stderr)

        def _parse_ckpt_path(self) -> None:
            # LightningCLI reads the checkpoint's hyperparameters (weights only) right after parsing
            sub = self.config.get("subcommand")
            if sub:
                check_ckpt_path(self.config[sub].get("ckpt_path"))
            super()._parse_ckpt_path()

    with contextlib.ExitStack() as held:  # the fit folder's lock, for the whole run
        TravCLI(
            model_class=TravTask,
            datamodule_class=TravDataModule,
            subclass_mode_model=True,
            subclass_mode_data=True,
            seed_everything_default=0,
            save_config_kwargs={"overwrite": True},
            # usage: lightning-trav [options] <command> (not sys.argv[0]); LightningCLI shows the defaults itself
            parser_kwargs={"prog": PROG},
            # whatever the config and logger: fit prints its split and selection, keeps best.txt and the curves
            trainer_defaults={"callbacks": [FitSummary(), LearningCurves()]} if subcommand == "fit" else None,
            args=[subcommand, *argv],
        )
    return 0


def fill_run_dirs(cfg: Any) -> None:
    """Point unset checkpoint and log folders at ``trainer.default_root_dir``.

    One flag (``--trainer.default_root_dir OUT``) then puts a run's checkpoints, logs and maps together.
    """
    trainer = cfg.get("trainer")
    if trainer is None:
        return
    root = trainer.get("default_root_dir") or "."
    for cb in trainer.get("callbacks") or []:
        path = str(getattr(cb, "class_path", ""))
        args = getattr(cb, "init_args", None)
        if path.endswith("ModelCheckpoint") and args is not None and args.get("dirpath") is None:
            args["dirpath"] = os.path.join(root, "checkpoints")
    logger = trainer.get("logger")
    for lg in logger if isinstance(logger, list) else [logger]:
        args = getattr(lg, "init_args", None)
        if args is not None and "save_dir" in args and args.get("save_dir") is None:
            args["save_dir"] = root


def secondary_rank() -> bool:
    """True in a process that a distributed launcher started besides rank 0.

    Rank 0 holds the fit folder's lock for the whole run; the other ranks must not contend for it.
    """
    return any(os.environ.get(v, "0") not in ("", "0") for v in _RANK_VARS)


def check_ckpt_path(ckpt_path: Any, trusted: bool = False) -> None:
    """InputError unless ``--ckpt_path`` is a readable checkpoint (missing, truncated, pickled).

    Weights only, as LightningCLI and the Trainer load it, so a file they would refuse fails
    here with one line instead of a traceback from inside Lightning; so do hyperparameters this
    version's typed network options reject (LightningCLI rebuilds the model from them).
    """
    if ckpt_path is None or str(ckpt_path) in _CKPT_KEYWORDS or str(ckpt_path).startswith("registry:"):
        return
    path = Path(ckpt_path)
    if path.is_dir():
        raise InputError(f"{path}: --ckpt_path names a folder, not a checkpoint file")
    from lightning_trav.models.network import _load_checkpoint  # the one checkpoint reader

    ckpt = _load_checkpoint(path, trusted)
    hparams = ckpt.get("hyper_parameters") if isinstance(ckpt, dict) else None
    if isinstance(hparams, dict) and hparams.get("network") is not None:
        from lightning_trav.models.options import NetworkOptions

        try:
            NetworkOptions.from_dict(hparams["network"])
        except InputError as exc:
            raise InputError(f"{path}: the checkpoint's hyperparameters do not fit this version ({exc})") from None
