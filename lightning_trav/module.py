"""TravTask: the LightningModule around the traversability network and the composite loss."""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np
import torch
from lightning.pytorch import LightningModule

from lightning_trav import InputError
from lightning_trav.data.training.feature_cache import FeatureCache, cache_key
from lightning_trav.losses.options import LossOptions
from lightning_trav.models.options import NetworkOptions

OPTIMIZERS = ("adamw", "adam", "sgd")
SCHEDULERS = ("cosine", "plateau", "none")
CACHE_DTYPES = ("float32", "float16", "bfloat16")

log = logging.getLogger(__name__)


class TravTask(LightningModule):
    """Trains ``TravNet`` with ``TravLoss``; logs every loss term; whole-scene ``predict``.

    Hooks follow torchgeo's ``BaseTask``: ``__init__`` saves the hyperparameters (the network's
    kwargs under ``hparams['network']``, which export reads back), then ``configure_models``
    and ``configure_losses`` build the parts.
    """

    def __init__(
        self,
        network: NetworkOptions | None = None,
        loss: LossOptions = LossOptions(),
        optimizer: str = "adamw",
        lr: float = 1e-3,
        weight_decay: float = 1e-4,
        scheduler: str = "cosine",
        warmup_steps: int = 0,
        min_lr_ratio: float = 0.01,
        feature_cache: bool = True,
        feature_cache_dir: str | None = None,
        feature_cache_gb: float = 2.0,
        feature_cache_dtype: str = "float32",
        predict_tile: int = 512,
        predict_overlap: int = 64,
        constraints: dict[str, Any] | None = None,
        val_routes: int = 16,
        val_maps: int = 2,
        init_weights: str | None = None,
        val_truth: str | None = "auto",
        channels_last: bool = False,
    ) -> None:
        """Build the network and loss from their kwargs.

        Args:
            network: the network's options (``NetworkOptions``, or a dict of its keys; saved as a plain dict).
            loss: ``lightning_trav.losses.LossOptions`` (variant A-E, objective nnpu or
                maxent_irl, weights, corridor radius, ``warmup_epochs`` of the anchor/prior ramp,
                ``prior``: pi, or None to estimate it from the training split, IRL options), or a
                dict of its keys (a checkpoint's hyperparameters; missing keys take defaults).
            optimizer: adamw, adam or sgd (momentum 0.9), over the trainable parameters only.
            lr: peak learning rate.
            weight_decay: the optimiser's weight decay.
            scheduler: cosine (per step, after ``warmup_steps`` of linear warm-up, down to
                ``min_lr_ratio * lr``), plateau (on val_loss) or none.
            warmup_steps: steps of linear warm-up before the cosine decay.
            min_lr_ratio: the cosine schedule's final learning rate, as a share of ``lr``.
            feature_cache: reuse frozen imagery-encoder features across steps (frozen only).
            feature_cache_dir: also keep them on disk (reused by later runs).
            feature_cache_gb: memory bound of the feature cache.
            feature_cache_dtype: storage precision of the cached features (float16 halves the
                memory of large ViT feature maps).
            predict_tile: tile size (LiDAR cells) of the tiled whole-scene inference in ``predict``.
            predict_overlap: overlap of neighbouring tiles (cells), blended across the seam.
            constraints: thresholds of the evidence-based lethal/unknown mask
                (``lightning_trav.runtime.constraints.Constraints`` keys; None: its defaults). Stored
                complete in the checkpoint, so export and deploy apply exactly these.
            val_routes: trajectories of the validation scenes planned (K = 4, the benchmark's) at the
                end of each validation epoch to log ``val_dfrechet_m`` (d_F@1, what selects the
                checkpoint), ``val_dfrechet_k_m`` (d_F@K) and ``val_dfrechet_se_m`` (the standard
                error of d_F@1 over these drives); 0 turns route validation off.
            val_maps: validation scenes whose T map is logged as an image each epoch.
            init_weights: a TravTask checkpoint whose network weights (only: no optimiser, epoch
                or schedule) initialise ``fit``, e.g. a synthetic-world pretraining to fine-tune.
            val_truth: the true cost of the validation scenes, to log ``val_truth_spearman`` and
                ``val_truth_cost_on_lethal`` of the planner's cost against it: ``auto`` (the
                synthetic world's ``truth/<scene>_cost.tif`` when the scene was prepared from one),
                a path pattern with ``{scene}``, or None.
            channels_last: hold the network's weights and inputs channels-last (NHWC): oneDNN's
                convolutions run faster on that layout on CPU (benchmarks/bench_train_step.py).
                Only the memory layout changes: the same arithmetic up to float rounding, and the
                checkpoint's weights load into either layout (export and deploy never see it).
        """
        super().__init__()
        network = NetworkOptions.from_dict(network).as_kwargs()  # hparams hold plain dicts (weights_only loading)
        if optimizer not in OPTIMIZERS:
            raise InputError(f"model.optimizer: '{optimizer}' is not one of {list(OPTIMIZERS)}")
        if scheduler not in SCHEDULERS:
            raise InputError(f"model.scheduler: '{scheduler}' is not one of {list(SCHEDULERS)}")
        if not isinstance(channels_last, bool):  # a YAML "false" string would read as True
            raise InputError(f"model.channels_last: {channels_last!r} is not true or false")
        if feature_cache_dtype not in CACHE_DTYPES:
            raise InputError(f"model.feature_cache_dtype: '{feature_cache_dtype}' is not one of {list(CACHE_DTYPES)}")
        from lightning_trav.runtime.constraints import Constraints

        self.constraints = Constraints.from_dict(constraints, "model.constraints")
        loss = self._loss_options(loss).to_dict()  # primitives: checkpoints load weights-only
        self.save_hyperparameters()
        self.hparams["constraints"] = self.constraints.to_dict()  # complete, whatever the defaults become
        self.configure_models()
        self.configure_losses()
        # Saved with the checkpoint so that resume and test use the prior training used.
        prior = getattr(self.loss, "prior", None)
        self.register_buffer("class_prior", torch.tensor(math.nan if prior is None else float(prior)))
        self._cache: FeatureCache | None = None
        self._routes: list | None = None  # the validation routes (route_validation.RouteQuery), chosen once
        self._map_dirs: list = []
        self._grid: dict | None = None  # the training scenes' grid, saved as checkpoint["grid"]

    # -- parts -------------------------------------------------------------------------------
    def configure_models(self) -> None:
        """The network, from ``hparams['network']``."""
        from lightning_trav.models.network import network_from_options

        self.net = network_from_options(NetworkOptions.from_dict(self.hparams.network))
        if self.hparams.get("channels_last", False):
            self.net.to(memory_format=torch.channels_last)

    def configure_losses(self) -> None:
        """The composite loss, from ``hparams['loss']``."""
        from lightning_trav.losses import TravLoss

        self.loss = TravLoss(self._loss_options(self.hparams.loss))

    @staticmethod
    def _loss_options(value: LossOptions | dict[str, Any] | None) -> LossOptions:
        """Typed loss options from the CLI's dataclass or a (checkpoint's) dict; InputError if invalid."""
        try:
            return LossOptions.from_value(value)
        except (TypeError, ValueError) as exc:
            raise InputError(f"model.loss: {value} is not a valid loss configuration ({exc})") from None

    @property
    def feature_cache(self) -> FeatureCache | None:
        """The frozen-encoder feature cache (None when the encoder trains or caching is off)."""
        if self._cache is None and self.hparams.feature_cache and getattr(self.net, "image_encoder_frozen", False):
            self._cache = FeatureCache(
                max_bytes=int(self.hparams.feature_cache_gb * 1024**3), disk_dir=self.hparams.feature_cache_dir,
                dtype=getattr(torch, self.hparams.feature_cache_dtype),
            )
        return self._cache

    def setup(self, stage: str) -> None:
        """Estimate the corridor prior pi on the training split when the config does not fix it."""
        if stage == "fit" and torch.isnan(self.class_prior):
            dm = getattr(self.trainer, "datamodule", None)
            if dm is None or not hasattr(dm, "class_prior"):
                raise InputError("model.loss.prior: not set and no datamodule to estimate it from")
            # Ablation E supervises T with every trajectory, the others one trajectory per crop.
            mask = "traj_agg" if getattr(self.loss, "variant", "D") == "E" else "traj_mask"
            pi = dm.class_prior(mask=mask, radius=int(self.loss.corridor_radius))
            self.class_prior.fill_(pi)
        self._sync_prior()
        if stage == "fit":
            self._prepare_fit()

    def _sync_prior(self) -> None:
        """Hand the stored pi to the loss (after setup, or after a checkpoint restored it)."""
        pi = float(self.class_prior)
        if math.isfinite(pi):
            self.loss.set_prior(pi)

    def on_load_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        """Refuse, in one line, a checkpoint whose weights do not fit this configuration."""
        own = self.state_dict()
        theirs = checkpoint.get("state_dict", {})
        if "class_prior" in theirs and math.isfinite(float(theirs["class_prior"])):
            self.loss.set_prior(float(theirs["class_prior"]))
        missing = [k for k in own if k not in theirs]
        unexpected = [k for k in theirs if k not in own]
        wrong = [k for k in own if k in theirs and tuple(theirs[k].shape) != tuple(own[k].shape)]
        if missing or unexpected or wrong:
            path = getattr(getattr(self, "_trainer", None), "ckpt_path", None) or "checkpoint"
            net = checkpoint.get("hyper_parameters", {}).get("network")
            detail = (f"{len(missing)} missing, {len(unexpected)} unexpected, {len(wrong)} mis-shaped "
                      f"tensors (e.g. {(wrong or missing or unexpected)[0]})")
            raise InputError(
                f"{path}: checkpoint does not match the configured network ({detail}); "
                f"it was trained with network={net}"
            )

    # -- steps -------------------------------------------------------------------------------
    def _image_feats(self, batch: dict) -> torch.Tensor | None:
        """Cached frozen-encoder features of the batch's crops, or None to encode in forward."""
        cache = self.feature_cache
        if cache is None or "window" not in batch:
            return None
        enc_id, scale = str(self.net.encoder_id), int(self.net.image_scale)
        keys = [
            cache_key(s, w.tolist(), int(t), enc_id, scale)
            for s, w, t in zip(batch.get("scene_key", batch["scene"]), batch["window"], batch["transform"])
        ]
        return cache.get_or_compute(keys, batch["image"], self.net.encode_image)

    def forward(self, image, lidar, start=None, goal=None, image_feats=None) -> dict:
        """The network's outputs (traversability, path_logits)."""
        if self.hparams.get("channels_last", False):
            nhwc = torch.channels_last
            image, lidar = (None if x is None else x.contiguous(memory_format=nhwc) for x in (image, lidar))
        return self.net(image, lidar, start=start, goal=goal, image_feats=image_feats)

    def fractional_epoch(self, batch_idx: int) -> float:
        """Epoch + share of this epoch's batches done: alpha_aux ramps every step, not per epoch."""
        n = getattr(self._trainer, "num_training_batches", 1) if self._trainer is not None else 1
        n = int(n) if isinstance(n, int) or (isinstance(n, float) and math.isfinite(n)) else 1
        n = max(1, n)
        return self.current_epoch + min(batch_idx, n) / n

    def _shared_step(self, batch: dict, stage: str, epoch: float) -> torch.Tensor:
        out = self(batch["image"], batch["lidar"], batch["start"], batch["goal"], self._image_feats(batch))
        terms = self.loss(out, batch, epoch=epoch)
        bs = batch["lidar"].shape[0]
        train = stage == "train"
        kw = {"on_step": train, "on_epoch": not train, "batch_size": bs, "sync_dist": not train}
        for name, value in terms.items():
            if name in ("total", "alpha"):
                continue
            key = f"{stage}_{name}" if name == "pu_delta" else f"{stage}_loss_{name}"
            self.log(key, value, **kw)
        if train:
            self.log("alpha_aux", terms["alpha"], on_step=True, on_epoch=False, batch_size=bs)
        self.log(f"{stage}_loss", terms["total"], prog_bar=True, **kw)
        return terms["total"]

    def training_step(self, batch: dict, batch_idx: int) -> torch.Tensor:
        """Loss with the anchors/priors weighted by alpha_aux at this step's fractional epoch."""
        return self._shared_step(batch, "train", self.fractional_epoch(batch_idx))

    # Evaluation uses the full objective (alpha = 1, the ramp's end) so that val_loss, the
    # checkpoint monitor, measures the same thing in every epoch.
    def validation_step(self, batch: dict, batch_idx: int) -> torch.Tensor:
        """val_loss and its terms."""
        return self._shared_step(batch, "val", self._full_epoch)

    def test_step(self, batch: dict, batch_idx: int) -> torch.Tensor:
        """test_loss and its terms on the held-out scenes."""
        return self._shared_step(batch, "test", self._full_epoch)

    @property
    def _full_epoch(self) -> float:
        return max(float(getattr(self.loss, "warmup_epochs", 0.0)), 0.0)

    def predict_scene(self, image: np.ndarray, lidar: np.ndarray) -> np.ndarray:
        """Traversability (H, W) of a whole scene: tiled, seams blended (lightning_trav.inference)."""
        from lightning_trav.inference import tiled_predict

        net = self.net

        def run(img: np.ndarray, lid: np.ndarray) -> np.ndarray:
            x = torch.from_numpy(img).to(self.device)
            y = torch.from_numpy(lid).to(self.device)
            return net(x, y)["traversability"].float().cpu().numpy()

        fixed = getattr(net, "fixed_tile", None)
        tile = int(fixed) if fixed else int(self.hparams.predict_tile)
        overlap = min(int(self.hparams.predict_overlap), tile // 2)
        multiple = int(getattr(net, "size_multiple", 16) or 16)
        return tiled_predict(run, image, lidar, int(net.image_scale), tile=tile, overlap=overlap,
                             fixed_tile=bool(fixed), multiple=multiple)

    def predict_step(self, batch: dict, batch_idx: int, dataloader_idx: int = 0) -> list[dict]:
        """Per scene: {'scene', 'path', 'traversability' (H, W) float32}; written by TravPredictionWriter."""
        out = []
        for i in range(batch["lidar"].shape[0]):
            t = self.predict_scene(batch["image"][i].cpu().numpy(), batch["lidar"][i].cpu().numpy())
            out.append({"scene": batch["scene"][i], "path": batch["path"][i], "traversability": t})
        return out

    # -- fit preparation, route validation, what the checkpoint records ------------------------
    def _prepare_fit(self) -> None:
        """Training grid (one g_res), weights-only initialisation, the validation routes."""
        from lightning_trav.checkpoint_extras import grid_mismatch, load_init_weights, training_grid

        dm = getattr(self.trainer, "datamodule", None)
        if dm is not None and hasattr(dm, "split_dirs"):
            self._grid = training_grid(dm.split_dirs("train"), int(self.net.image_scale))
        if self.hparams.init_weights and self.trainer.ckpt_path is None:  # a resume restores its own weights
            diff = grid_mismatch(load_init_weights(self.net, self.hparams.init_weights), self._grid)
            if diff:  # features learnt per cell (slopes, widths) do not transfer across cell sizes
                log.warning("%s: pretrained on another grid than these scenes (%s)", self.hparams.init_weights, diff)
        if not self._select_routes():
            from lightning_trav.route_validation import FALLBACK_METRIC, METRIC, retarget_checkpoints

            if retarget_checkpoints(self.trainer.checkpoint_callbacks):  # val_routes 0, or no route to score
                log.warning("no validation route is scored: the checkpoint monitors %s instead of %s",
                            FALLBACK_METRIC, METRIC)

    def _select_routes(self) -> list:
        """The routes scored each validation epoch: val scenes', else training scenes' (chosen once)."""
        if self._routes is not None:
            return self._routes
        from lightning_trav.route_validation import select_routes

        self._routes, self._map_dirs = [], []
        dm = getattr(self.trainer, "datamodule", None)
        if dm is None or not hasattr(dm, "split_dirs"):
            return self._routes
        for split in ("val", "train"):
            dirs = sorted(dm.split_dirs(split))
            routes = select_routes(dirs, int(self.hparams.val_routes))
            if routes or not self.hparams.val_routes:
                self._map_dirs = dirs[: max(0, int(self.hparams.val_maps))]
                self._routes = routes
                break
            log.warning("no goal-directed trajectory in the %s scenes to score routes on", split)
        return self._routes

    def _predict_loaded_scene(self, scene) -> np.ndarray:
        """T (H, W) of a loaded scene, by the tiled whole-scene inference of ``predict``."""
        from lightning_trav.benchmark.learned import model_imagery
        from lightning_trav.data.channels import build_lidar_stack

        image = model_imagery(scene, int(self.net.image_scale))
        lidar = build_lidar_stack(scene.rasters, scene.meta.height_offset, self.net.lidar_channels, str(scene.path))
        return self.predict_scene(image, lidar)

    def on_validation_epoch_end(self) -> None:
        """``val_dfrechet_m``: mean d_F@1 (m) of routes planned on the constrained cost; T maps as images."""
        from lightning_trav.map_logging import log_maps
        from lightning_trav.route_validation import METRIC, METRIC_K, METRIC_SE, score_routes, standard_error

        trainer = self.trainer
        # A fresh fit's sanity check runs the whole validation before the first step: the
        # learning curves' row at initialisation (not a monitored value: Lightning resets it).
        at_init = trainer.sanity_checking
        if at_init and (trainer.ckpt_path is not None or trainer.fast_dev_run):
            return
        routes = self._select_routes()
        maps = self._map_dirs if trainer.is_global_zero and not trainer.fast_dev_run and not at_init else []
        if trainer.fast_dev_run:
            routes = routes[:1]  # a smoke run checks that it works, not what it measures
        if not routes and not maps:
            return
        # Each process plans its share of the routes; sums and counts add up across processes.
        mine = routes[trainer.global_rank :: max(1, trainer.world_size)]
        with torch.no_grad():
            scores = score_routes(self._predict_loaded_scene, mine, self.constraints, maps,
                                  truth=self.hparams.get("val_truth", "auto"))
        if maps:
            log_maps(trainer.loggers, scores.maps, self.current_epoch, self.global_step)
        if not routes:
            return
        d1 = scores.d_frechet_m
        spear = [a["spearman"] for a in scores.truth.values() if math.isfinite(a["spearman"])]
        lethal = [a["cost_on_lethal"] for a in scores.truth.values() if math.isfinite(a["cost_on_lethal"])]
        sums = [sum(d1), sum(x * x for x in d1), len(d1), scores.failed, sum(scores.d_frechet_k_m),
                sum(spear), len(spear), sum(lethal), len(lethal)]
        totals = torch.tensor(sums, dtype=torch.float64, device=self.device)
        totals = trainer.strategy.reduce(totals, reduce_op="sum") if trainer.world_size > 1 else totals
        total, total_sq, n, failed, total_k, s_sum, s_n, l_sum, l_n = (float(v) for v in totals)
        self.log(METRIC, total / n if n else math.nan, prog_bar=True)
        self.log(METRIC_K, total_k / n if n else math.nan)
        self.log(METRIC_SE, standard_error(total, total_sq, n))
        self.log("val_routes_failed", failed)
        if s_n or l_n:  # scenes with a known true cost (synthetic worlds)
            self.log("val_truth_spearman", s_sum / s_n if s_n else math.nan)
            self.log("val_truth_cost_on_lethal", l_sum / l_n if l_n else math.nan)

    def on_save_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        """Record the training grid (``checkpoint["grid"]``: g_res, img_res, image_scale) for export."""
        if self._grid is not None:
            checkpoint["grid"] = dict(self._grid)

    # -- optimisation ------------------------------------------------------------------------
    def configure_optimizers(self) -> dict:
        """Optimiser over trainable parameters (a frozen encoder is left out) and its schedule."""
        h = self.hparams
        params = [p for p in self.parameters() if p.requires_grad]
        if h.optimizer == "adamw":
            opt = torch.optim.AdamW(params, lr=h.lr, weight_decay=h.weight_decay)
        elif h.optimizer == "adam":
            opt = torch.optim.Adam(params, lr=h.lr, weight_decay=h.weight_decay)
        else:
            opt = torch.optim.SGD(params, lr=h.lr, momentum=0.9, weight_decay=h.weight_decay)
        if h.scheduler == "none":
            return {"optimizer": opt}
        if h.scheduler == "plateau":
            sched = torch.optim.lr_scheduler.ReduceLROnPlateau(opt, factor=0.5, patience=2)
            return {"optimizer": opt, "lr_scheduler": {"scheduler": sched, "monitor": "val_loss"}}
        total = max(1, int(self.trainer.estimated_stepping_batches))
        warm = max(0, int(h.warmup_steps))
        floor = float(h.min_lr_ratio)

        def factor(step: int) -> float:
            if step < warm:
                return (step + 1) / (warm + 1)
            p = min(1.0, (step - warm) / max(1, total - warm))
            return floor + (1 - floor) * 0.5 * (1 + math.cos(math.pi * p))

        sched = torch.optim.lr_scheduler.LambdaLR(opt, factor)
        return {"optimizer": opt, "lr_scheduler": {"scheduler": sched, "interval": "step"}}
