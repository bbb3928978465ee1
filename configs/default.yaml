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
  # The sanity check runs the whole validation before the first step: learning_curves.csv's
  # row at initialisation (epoch -1), what the untrained T scores against the priors' start.
  num_sanity_val_steps: -1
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
        # Selected by routes: mean d_F@1 (m), the cheapest of K=4 routes planned on val trajectories each epoch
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
      # false: the path head reads only the shared features F, so nnPU's push down on the unlabeled
      # cells (most of every crop) no longer lowers T everywhere; T's correction learns from the
      # anchors and priors (true: path logits add logit(T), configs/coupled.yaml; models/network.py).
      # Measured on an unseen world, 3 seeds: docs/results.md, "Levers tried".
      trav_coupling: false
      decoder: unet  # heads at the LiDAR grid with a full-resolution LiDAR skip; bilinear: at 1/fusion_stride, resized
      # T = sigmoid(logit(P) + delta): starts as the LiDAR priors' map P, learns the correction
      # (models/prior_logit.py); free: T's logit is the head's output (configs/t_param_free.yaml).
      # Measured better on an unseen world: docs/results.md, "Learning must improve the map".
      t_param: residual_prior
    loss:
      variant: D
      # Anchors and priors at full weight from the first step: without the coupling they are T's
      # training signal, and T already starts at the priors (residual_prior), so the paper's
      # 3-epoch ramp (configs/paper.yaml) only halves that signal over a short fit.
      warmup_epochs: 0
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
