"""Command-line entry: ``synth``, ``prepare`` and ``benchmark``, then LightningCLI for the rest.

``python -m lightning_trav fit|validate|test|predict --config configs/default.yaml`` trains
and evaluates (LightningCLI: every constructor argument of TravTask, TravDataModule and the
Trainer is a config key); the data and benchmark subcommands have their own argparse CLIs.

Every command goes through one error boundary (``lightning_trav.cli_errors``): bad input prints
``error: <file>: <problem>`` and exits 2, a bug prints its traceback and exits 1. ``fit`` holds
an exclusive lock on its run folder (``trainer.default_root_dir``) while it runs.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import sys
from pathlib import Path
from typing import Any

from lightning_trav import InputError
from lightning_trav.cli_errors import run_cli

# Subcommands that are not Lightning's, dispatched before LightningCLI (module, function).
SUBCOMMANDS = {
    "synth": ("lightning_trav.synth.cli", "cli"),
    "prepare": ("lightning_trav.data.prepare_cli", "cli"),
    "benchmark": ("lightning_trav.benchmark.cli", "cli"),
}


def _fill_run_dirs(cfg: Any) -> None:
    """Unset checkpoint and log folders follow ``trainer.default_root_dir``, so that one flag
    (``--trainer.default_root_dir OUT``) puts a run's checkpoints, logs and maps together.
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


def _lightning_cli(args: list[str] | None) -> Any:
    """Build and run LightningCLI (imported here: torch stays out of ``import lightning_trav``)."""
    import warnings

    from lightning.pytorch.cli import LightningCLI

    from lightning_trav.data.datamodule import TravDataModule
    from lightning_trav.module import TravTask

    # main(args) from Python (tests, scripts) under another program's sys.argv is intended.
    warnings.filterwarnings("ignore", message="LightningCLI's args parameter is intended")
    from lightning_trav.output_dirs import LOCK_NAME, folder_lock

    class TravCLI(LightningCLI):
        """LightningCLI with run folders derived from default_root_dir, a locked fit folder and a
        checked ``--ckpt_path``.
        """

        def before_instantiate_classes(self) -> None:
            cfg = self.config[self.subcommand] if self.subcommand else self.config
            _fill_run_dirs(cfg)
            if self.subcommand == "fit" and not _secondary_rank():  # before building: a busy folder fails at once
                trainer = cfg.get("trainer")
                root = Path((trainer.get("default_root_dir") if trainer is not None else None) or ".")
                held.enter_context(folder_lock(root / LOCK_NAME, root, "fit"))

        def _parse_ckpt_path(self) -> None:
            # LightningCLI reads the checkpoint's hyperparameters (weights only) right after parsing
            sub = self.config.get("subcommand")
            if sub:
                check_ckpt_path(self.config[sub].get("ckpt_path"))
            super()._parse_ckpt_path()

    with contextlib.ExitStack() as held:  # the fit folder's lock, for the whole run
        return TravCLI(
            model_class=TravTask,
            datamodule_class=TravDataModule,
            subclass_mode_model=True,
            subclass_mode_data=True,
            seed_everything_default=0,
            save_config_kwargs={"overwrite": True},
            args=args,
        )


# Rank variables of the launchers (Lightning's DDP subprocess launcher, torchrun, SLURM).
_RANK_VARS = ("RANK", "LOCAL_RANK", "NODE_RANK", "SLURM_PROCID")


def _secondary_rank() -> bool:
    """True in a process a distributed launcher started besides rank 0: rank 0 holds the fit
    folder's lock for the whole run, the other ranks must not contend for it.
    """
    return any(os.environ.get(v, "0") not in ("", "0") for v in _RANK_VARS)


# Values of ``ckpt_path`` that Lightning resolves itself (not file paths).
_CKPT_KEYWORDS = {"best", "last", "hpc", "registry"}


def check_ckpt_path(ckpt_path: Any, trusted: bool = False) -> None:
    """InputError unless ``--ckpt_path`` is a readable checkpoint (missing, truncated, pickled).

    Weights only, as LightningCLI and the Trainer load it, so a file they would refuse fails
    here with one line instead of a traceback from inside Lightning.
    """
    if ckpt_path is None or str(ckpt_path) in _CKPT_KEYWORDS or str(ckpt_path).startswith("registry:"):
        return
    path = Path(ckpt_path)
    if path.is_dir():
        raise InputError(f"{path}: --ckpt_path names a folder, not a checkpoint file")
    from lightning_trav.models.network import _load_checkpoint  # the one checkpoint reader

    _load_checkpoint(path, trusted)


def _run(argv: list[str], from_sys_argv: bool) -> int:
    if argv and argv[0] in SUBCOMMANDS:
        mod, fn = SUBCOMMANDS[argv[0]]
        return int(getattr(importlib.import_module(mod), fn)(argv[1:]) or 0)
    # args=None lets LightningCLI read sys.argv itself (it warns when given both).
    _lightning_cli(None if from_sys_argv else argv)
    return 0


def main(args: list[str] | None = None) -> int:
    """Run one subcommand; bad input prints ``error: <message>`` and returns 2, a bug raises."""
    argv = list(sys.argv[1:] if args is None else args)
    return run_cli(lambda: _run(argv, args is None))
