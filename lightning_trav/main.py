"""Command-line entry: ``synth``, ``prepare`` and ``benchmark``, then LightningCLI for the rest.

``python -m lightning_trav fit|validate|test|predict --config configs/default.yaml`` trains
and evaluates (LightningCLI: every constructor argument of TravTask, TravDataModule and the
Trainer is a config key); the data and benchmark subcommands have their own argparse CLIs.
"""

from __future__ import annotations

import importlib
import sys
from typing import Any

from lightning_trav import InputError

# Subcommands that are not Lightning's, dispatched before LightningCLI (module, function).
SUBCOMMANDS = {
    "synth": ("lightning_trav.data.synth.cli", "cli"),
    "prepare": ("lightning_trav.data.prepare", "cli"),
    "benchmark": ("lightning_trav.benchmark.cli", "cli"),
}


def _lightning_cli(args: list[str] | None) -> Any:
    """Build and run LightningCLI (imported here: torch stays out of ``import lightning_trav``)."""
    import warnings

    from lightning.pytorch.cli import LightningCLI

    from lightning_trav.data.datamodule import TravDataModule
    from lightning_trav.module import TravTask

    # main(args) from Python (tests, scripts) under another program's sys.argv is intended.
    warnings.filterwarnings("ignore", message="LightningCLI's args parameter is intended")
    return LightningCLI(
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
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0
