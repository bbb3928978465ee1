"""Command-line entry: ``synth``, ``prepare`` and ``benchmark``, then LightningCLI for the rest.

``python -m lightning_trav fit|validate|test|predict --config configs/default.yaml`` trains
and evaluates (LightningCLI: every constructor argument of TravTask, TravDataModule and the
Trainer is a config key); the data and benchmark subcommands have their own argparse CLIs.
"""

from __future__ import annotations

import importlib
import os
import sys
from typing import Any

from lightning_trav import InputError

# Subcommands that are not Lightning's, dispatched before LightningCLI (module, function).
SUBCOMMANDS = {
    "synth": ("lightning_trav.data.synth.cli", "cli"),
    "prepare": ("lightning_trav.data.prepare", "cli"),
    "benchmark": ("lightning_trav.benchmark.cli", "cli"),
}


def _fill_run_dirs(cfg: Any) -> None:
    """Unset checkpoint and log folders follow ``trainer.default_root_dir``, so that one flag
    (``--trainer.default_root_dir OUT``) puts a run's checkpoints, logs and maps together."""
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
    class TravCLI(LightningCLI):
        """LightningCLI with run folders derived from default_root_dir."""

        def before_instantiate_classes(self) -> None:
            cfg = self.config[self.subcommand] if self.subcommand else self.config
            _fill_run_dirs(cfg)

    return TravCLI(
        model_class=TravTask,
        datamodule_class=TravDataModule,
        subclass_mode_model=True,
        subclass_mode_data=True,
        seed_everything_default=0,
        save_config_kwargs={"overwrite": True},
        args=args,
    )


def main(args: list[str] | None = None) -> int:
    """Run one subcommand; bad input prints ``error: <message>`` and returns 2."""
    argv = list(sys.argv[1:] if args is None else args)
    try:
        if argv and argv[0] in SUBCOMMANDS:
            mod, fn = SUBCOMMANDS[argv[0]]
            return int(getattr(importlib.import_module(mod), fn)(argv[1:]) or 0)
        # args=None lets LightningCLI read sys.argv itself (it warns when given both).
        _lightning_cli(None if args is None else argv)
    except Exception as exc:
        cause = _input_error(exc)
        if cause is None:
            raise
        print(f"error: {cause}", file=sys.stderr)
        return 2
    return 0


def _input_error(exc: BaseException) -> InputError | None:
    """The InputError behind ``exc``: jsonargparse wraps errors raised while it instantiates
    the model or data module (e.g. a missing weights file) in its own ValueError."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, InputError):
            return exc
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return None
