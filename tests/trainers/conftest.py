"""Helpers for the CLI smoke tests: run ``main([...])``, small-run overrides, config overlays."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = ROOT / "configs"

# Shrinks any config to a few tiny steps on the test scenes.
SMALL = [
    "--trainer.accelerator", "cpu",
    "--trainer.devices", "1",
    "--data.init_args.crop", "32",
    "--data.init_args.batch_size", "2",
    "--data.init_args.samples_per_epoch", "8",
    "--data.init_args.eval_samples_per_scene", "2",
    "--data.init_args.prior_samples", "8",
    "--trainer.enable_progress_bar", "false",
    "--trainer.enable_model_summary", "false",
]


def overlay(tmp: Path, logger: str = "csv") -> Path:
    """A config overlay sending checkpoints, logs and predictions under ``tmp``."""
    tmp.mkdir(parents=True, exist_ok=True)
    loggers = {
        "csv": {"class_path": "lightning.pytorch.loggers.CSVLogger",
                "init_args": {"save_dir": str(tmp / "logs"), "name": "csv", "version": 0}},
        "wandb": {"class_path": "lightning.pytorch.loggers.WandbLogger",
                  "init_args": {"save_dir": str(tmp / "logs"), "project": "lightning_trav_test", "offline": True}},
    }
    cfg = {
        "trainer": {
            "default_root_dir": str(tmp),
            "logger": loggers[logger],
            "callbacks": [
                {"class_path": "lightning.pytorch.callbacks.ModelCheckpoint",
                 "init_args": {"dirpath": str(tmp / "ckpt"), "monitor": "val_dfrechet_m", "mode": "min",
                               "save_last": True, "save_top_k": 1, "filename": "{epoch}-{val_dfrechet_m:.2f}"}},
                {"class_path": "lightning_trav.predict_writer.TravPredictionWriter",
                 "init_args": {"output_dir": str(tmp / "pred")}},
            ],
        }
    }
    path = tmp / "overlay.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def run_main(capsys: pytest.CaptureFixture, args: list[str]) -> tuple[int, str, str]:
    """``lightning_trav.main.main(args)`` -> (exit code, stdout, stderr); SystemExit is a code."""
    from lightning_trav.main import main

    try:
        rc = main([str(a) for a in args])
    except SystemExit as exc:  # argparse / LightningCLI exits (e.g. --print_config)
        rc = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    out, err = capsys.readouterr()
    return rc, out, err


def merged_config(capsys: pytest.CaptureFixture, *configs: str) -> dict:
    """The config ``fit --config configs/<c>.yaml ...`` resolves to (``--print_config``), as a dict."""
    args = [a for c in configs for a in ("--config", CONFIGS / f"{c}.yaml")]
    rc, out, err = run_main(capsys, ["fit", *args, "--print_config"])
    assert rc == 0, err
    return yaml.safe_load(out)


@pytest.fixture(scope="session")
def trained(prepared_scenes: Path, tmp_path_factory: pytest.TempPathFactory) -> dict:
    """One short real fit with the default config (1 epoch, 4 steps): its folder and last.ckpt.

    The anchors and priors ramp in over 3 epochs here (the paper's schedule, ``configs/paper.yaml``;
    the default has none) so ``test_fit_logs_every_term_and_ramps_alpha_per_step`` sees the ramp.
    """
    from lightning_trav.main import main

    tmp = tmp_path_factory.mktemp("trained")
    rc = main([
        "fit", "--config", str(CONFIGS / "default.yaml"), "--config", str(overlay(tmp)), *SMALL,
        "--data.init_args.scenes_root", str(prepared_scenes),
        "--trainer.max_epochs", "1", "--trainer.log_every_n_steps", "1",
        "--model.init_args.loss.warmup_epochs", "3",
    ])
    assert rc == 0
    metrics = tmp / "logs" / "csv" / "version_0" / "metrics.csv"
    return {"dir": tmp, "ckpt": tmp / "ckpt" / "last.ckpt", "metrics": metrics}
