"""LightningDataModule over a folder of prepared scenes, with scene-level splits."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
from lightning.pytorch import LightningDataModule
from torch.utils.data import DataLoader

from lightning_trav import InputError
from lightning_trav.data.training.dataset import RandomIndexSampler, SceneDataset, TravDataset
from lightning_trav.data.training.heatmaps import DEFAULT_SIGMA
from lightning_trav.data.training.splits import scene_split, split_ids

log = logging.getLogger(__name__)


class TravDataModule(LightningDataModule):
    """Train/val/test crops and whole-scene predict over ``scenes_root`` (see splits.py)."""

    def __init__(
        self,
        scenes_root: str,
        crop: int = 64,
        batch_size: int = 8,
        num_workers: int = 0,
        samples_per_epoch: int = 256,
        eval_samples_per_scene: int = 8,
        split_file: str | None = None,
        seed: int = 0,
        val_fraction: float = 0.2,
        test_fraction: float = 0.2,
        augment: bool = True,
        heatmap_sigma: float = DEFAULT_SIGMA,
        window_stride: int | None = None,
        predict_split: str = "test",
        image_scale: int | None = None,
        prior_samples: int = 128,
        preload_scenes: bool = False,
    ) -> None:
        """``image_scale`` and ``window_stride`` default to what the attached model needs.

        Args:
            scenes_root: folder written by ``prepare`` (index.json + one folder per scene).
            crop: training/evaluation window side in LiDAR cells.
            batch_size: crops per batch (``predict``: one whole scene per batch).
            num_workers: DataLoader worker processes; each opens its own scene files.
            samples_per_epoch: random training crops per epoch (over all processes).
            eval_samples_per_scene: fixed validation/test windows per scene.
            split_file: JSON {"train": [...], "val": [...], "test": [...]} pinning the split.
            seed: seed of the split and of the training crops.
            val_fraction: share of the scene groups held out for validation.
            test_fraction: share of the scene groups held out for testing.
            augment: random flips and quarter turns of training crops.
            heatmap_sigma: width (cells) of the start/goal Gaussians.
            window_stride: crop origins snap to multiples of this (cells); None: 1, or crop // 8
                when the model's imagery encoder is frozen (so cached features are reused).
            predict_split: scenes that ``predict`` maps: train, val, test or all.
            image_scale: imagery pixels per LiDAR cell fed to the network; None: the model's.
            prior_samples: training crops drawn to estimate the corridor prior pi.
            preload_scenes: hold every train/val/test scene whole in memory (faster steps for a
                few small scenes); False reads each crop's window from disk, so memory does not
                grow with the number of scenes (docs/data_at_scale.md). Samples are identical.
        """
        super().__init__()
        self.save_hyperparameters()
        self.scenes_root = Path(scenes_root)
        self._priors: dict[tuple[str, int], float] = {}
        self.train_ds = self.val_ds = self.test_ds = self.predict_ds = None

    # -- model-dependent settings ------------------------------------------------------------
    def _model_net(self):
        trainer = getattr(self, "trainer", None)
        module = getattr(trainer, "lightning_module", None) if trainer is not None else None
        return getattr(module, "net", None)

    def _image_scale(self) -> int | None:
        if self.hparams.image_scale is not None:
            return int(self.hparams.image_scale)
        net = self._model_net()
        return int(net.image_scale) if net is not None and getattr(net, "image_scale", None) else None

    def _lidar_channels(self) -> tuple[str, ...]:
        """The attached model's LiDAR input channels (the defaults without a model)."""
        from lightning_trav.data.channels import LIDAR_CHANNELS

        net = self._model_net()
        return tuple(getattr(net, "lidar_channels", None) or LIDAR_CHANNELS)

    def _window_stride(self) -> int:
        if self.hparams.window_stride is not None:
            return int(self.hparams.window_stride)
        net = self._model_net()
        frozen = bool(getattr(net, "image_encoder_frozen", False)) if net is not None else False
        return max(1, self.hparams.crop // 8) if frozen else 1

    # -- splits ------------------------------------------------------------------------------
    def split_dirs(self, split: str) -> list[Path]:
        """Scene folders of one split of ``scenes_root``."""
        h = self.hparams
        return scene_split(self.scenes_root, split, h.split_file, h.seed, h.val_fraction, h.test_fraction)

    def splits(self) -> dict[str, list[str]]:
        """Scene ids per split."""
        h = self.hparams
        return split_ids(self.scenes_root, h.split_file, h.seed, h.val_fraction, h.test_fraction)

    def _dataset(self, dirs: list[Path], train: bool, split: str) -> TravDataset:
        h = self.hparams
        if not dirs:
            raise InputError(f"{self.scenes_root}: the '{split}' split holds no scenes")
        return TravDataset(
            dirs, crop=h.crop, image_scale=self._image_scale(), train=train,
            samples_per_epoch=h.samples_per_epoch, eval_samples_per_scene=h.eval_samples_per_scene,
            augment=h.augment, heatmap_sigma=h.heatmap_sigma, window_stride=self._window_stride(),
            seed=h.seed, preload=h.preload_scenes, lidar_channels=self._lidar_channels(),
        )

    def setup(self, stage: str) -> None:
        """Build the datasets of a stage (scenes are checked as they load)."""
        if stage == "fit":
            self.train_ds = self._dataset(self.split_dirs("train"), True, "train")
            val_dirs = self.split_dirs("val")
            if not val_dirs:
                # Too few scenes for a held-out validation split: validate on fixed training
                # windows so val_loss (the checkpoint monitor) still exists.
                log.warning("%s: no validation scenes; validating on training scenes", self.scenes_root)
                val_dirs = self.split_dirs("train")
            self.val_ds = self._dataset(val_dirs, False, "val")
        elif stage == "validate":
            self.val_ds = self._dataset(self.split_dirs("val") or self.split_dirs("train"), False, "val")
        elif stage == "test":
            self.test_ds = self._dataset(self.split_dirs("test"), False, "test")
        elif stage == "predict":
            dirs = self.split_dirs(self.hparams.predict_split)
            self.predict_ds = SceneDataset(dirs, image_scale=self._image_scale(), lidar_channels=self._lidar_channels())

    # -- corridor prior ----------------------------------------------------------------------
    def class_prior(self, mask: str = "traj_mask", radius: int = 5) -> float:
        """Pi of the nnPU loss: share of corridor cells in ``prior_samples`` fixed-seed training crops.

        Corridor cells are ``mask`` dilated by ``radius``, the loss's own corridor definition.
        """
        from lightning_trav.priors import estimate_class_prior

        key = (mask, int(radius))
        if key not in self._priors:
            if self.train_ds is None:
                self.train_ds = self._dataset(self.split_dirs("train"), True, "train")
            idx = np.random.default_rng(12345).integers(0, 2**62, size=max(1, self.hparams.prior_samples))
            masks = [self.train_ds[int(i)][mask] for i in idx]
            self._priors[key] = float(estimate_class_prior(masks, radius=int(radius)))
        return self._priors[key]

    # -- loaders -----------------------------------------------------------------------------
    def _loader(self, ds, **kw) -> DataLoader:
        h = self.hparams
        return DataLoader(
            ds, batch_size=kw.pop("batch_size", h.batch_size), num_workers=h.num_workers,
            persistent_workers=h.num_workers > 0, **kw,
        )

    def train_dataloader(self) -> DataLoader:
        """Fresh random crops every epoch."""
        sampler = RandomIndexSampler(self.hparams.samples_per_epoch, seed=self.hparams.seed)
        return self._loader(self.train_ds, sampler=sampler, drop_last=False)

    def val_dataloader(self) -> DataLoader:
        """Fixed validation windows."""
        return self._loader(self.val_ds, shuffle=False)

    def test_dataloader(self) -> DataLoader:
        """Fixed windows on the held-out test scenes."""
        return self._loader(self.test_ds, shuffle=False)

    def predict_dataloader(self) -> DataLoader:
        """One whole scene per batch."""
        return self._loader(self.predict_ds, batch_size=1, shuffle=False)
