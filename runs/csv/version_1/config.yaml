# lightning.pytorch==2.6.6
seed_everything: 0
trainer:
  accelerator: cpu
  strategy: auto
  devices: 1
  num_nodes: 1
  precision: null
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args:
      save_dir: runs
      name: csv
      version: null
      prefix: ''
      flush_logs_every_n_steps: 100
  callbacks:
  - class_path: lightning.pytorch.callbacks.ModelCheckpoint
    init_args:
      dirpath: /tmp/bmreal/train/checkpoints
      filename: '{epoch}-{val_loss:.4f}'
      monitor: val_loss
      verbose: false
      save_last: true
      save_top_k: 1
      save_on_exception: false
      save_weights_only: false
      mode: min
      auto_insert_metric_name: true
      every_n_train_steps: null
      train_time_interval: null
      every_n_epochs: null
      save_on_train_epoch_end: null
      enable_version_counter: true
  - class_path: lightning_trav.predict_writer.TravPredictionWriter
    init_args:
      output_dir: null
  fast_dev_run: false
  max_epochs: 8
  min_epochs: null
  max_steps: -1
  min_steps: null
  max_time: null
  limit_train_batches: null
  limit_val_batches: null
  limit_test_batches: null
  limit_predict_batches: null
  overfit_batches: 0.0
  val_check_interval: null
  check_val_every_n_epoch: 1
  num_sanity_val_steps: null
  log_every_n_steps: 4
  enable_checkpointing: null
  enable_progress_bar: false
  enable_model_summary: null
  accumulate_grad_batches: 1
  gradient_clip_val: null
  gradient_clip_algorithm: null
  deterministic: null
  benchmark: null
  inference_mode: true
  use_distributed_sampler: true
  profiler: null
  detect_anomaly: false
  barebones: false
  plugins: null
  sync_batchnorm: false
  reload_dataloaders_every_n_epochs: 0
  default_root_dir: /tmp/bmreal/train
  enable_autolog_hparams: true
  model_registry: null
model:
  class_path: lightning_trav.module.TravTask
  init_args:
    network:
      image_encoder: small_cnn
      image_scale: 4
      fusion_stride: 4
    loss:
      variant: D
      warmup_epochs: 3
    optimizer: adamw
    lr: 0.002
    weight_decay: 0.0001
    scheduler: cosine
    warmup_steps: 10
    min_lr_ratio: 0.01
    feature_cache: true
    feature_cache_dir: null
    feature_cache_gb: 2.0
    feature_cache_dtype: float32
    predict_tile: 256
    predict_overlap: 32
data:
  class_path: lightning_trav.data.datamodule.TravDataModule
  init_args:
    scenes_root: /tmp/bmreal/scenes
    crop: 64
    batch_size: 8
    num_workers: 0
    samples_per_epoch: 256
    eval_samples_per_scene: 16
    split_file: null
    seed: 0
    val_fraction: 0.2
    test_fraction: 0.2
    augment: true
    heatmap_sigma: 2.0
    window_stride: null
    predict_split: test
    image_scale: null
    prior_samples: 128
optimizer: null
lr_scheduler: null
ckpt_path: null
weights_only: null
