# Default: trains on the embedded synthetic world on a CPU in a few minutes.
#   python -m lightning_trav fit --config configs/default.yaml [--data.init_args.scenes_root DIR]
#   python -m lightning_trav predict --config configs/default.yaml --ckpt_path runs/.../last.ckpt
# Checkpoints: <default_root_dir>/checkpoints/last.ckpt (resume: fit --ckpt_path it); best.txt there names
# the selected one (by val_dfrechet_m), beside learning_curves.png/.csv (written whatever the logger).
# Logging: wandb, offline by default (no account needed; runs land in <default_root_dir>/wandb,
# upload later with `wandb sync DIR`). Online: --trainer.logger.init_args.offline false with
# WANDB_API_KEY set (or `wandb login`). CSV instead: --trainer.logger configs/logger_csv.yaml.
seed_everything: 0
trainer:
  accelerator: cpu
  devices: 1
  max_epochs: 6
  log_every_n_steps: 4
  default_root_dir: runs/default
  logger:
    class_path: lightning.pytorch.loggers.WandbLogger
    init_args:
      project: lightning_trav
      save_dir: null  # <default_root_dir>
      offline: true
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        dirpath: null  # <default_root_dir>/checkpoints
        # Selected by routes: mean d_F@1 (m) of K=1 routes planned on val trajectories each epoch
        # (model.init_args.val_routes); falls back to val_loss when no scene holds a route.
        monitor: val_dfrechet_m
        mode: min
        save_top_k: 1
        save_last: true
        filename: "{epoch}-{val_dfrechet_m:.2f}"
    - class_path: lightning_trav.predict_writer.TravPredictionWriter
      init_args:
        output_dir: null  # default: <default_root_dir>/predictions
model:
  class_path: lightning_trav.module.TravTask
  init_args:
    network:
      image_encoder: small_cnn
      image_scale: 2
      fusion_stride: 4
      trav_coupling: true  # path logits add logit(T); false: heads share only F (models/network.py)
      decoder: unet  # heads at the LiDAR grid with a full-resolution LiDAR skip; bilinear: at 1/fusion_stride, resized
      # T = sigmoid(logit(P) + delta): starts as the LiDAR priors' map P, learns the correction
      # (models/prior_logit.py); free: T's logit is the head's output (configs/t_param_free.yaml).
      # Measured better on an unseen world: docs/results.md, "Learning must improve the map".
      t_param: residual_prior
    loss:
      variant: D
      warmup_epochs: 3
    optimizer: adamw
    lr: 0.002
    weight_decay: 0.0001
    scheduler: cosine
    warmup_steps: 10
    predict_tile: 256
    predict_overlap: 32
    constraints: null  # lethal/unknown thresholds (runtime/constraints.py Constraints); null: its defaults
    val_routes: 16
    val_maps: 2
data:
  class_path: lightning_trav.data.training.datamodule.TravDataModule
  init_args:
    scenes_root: data/synth_default/scenes
    crop: 64
    batch_size: 8
    samples_per_epoch: 192
    eval_samples_per_scene: 16
    num_workers: 0
