# The paper's setting, for a GPU machine: frozen DINOv3-SAT ViT-L/16 (satellite-pretrained on
# SAT-493M) from a local weights file, 1024 x 1024 tiles, fusion at 256 x 256, bf16-mixed.
#   python -m lightning_trav fit --config configs/paper.yaml \
#       --data.init_args.scenes_root DIR \
#       --model.init_args.network.weights /path/to/dinov3_vitl16_pretrain_sat493m.pth
# Weights: Meta's original .pth or a timm / transformers .safetensors; the path must exist.
# GPUs without bf16 (pre-Ampere): --trainer.precision 16-mixed. Multi-GPU / multi-node: set
# --trainer.devices N [--trainer.num_nodes M]; strategy ddp shards the random crops per process.
# The frozen backbone's features are cached (keyed by scene, window, transform, weights
# digest) in memory and on disk: a 1024 tile is 4 x 1024 x 64 x 64 features (32 MiB at fp16).
seed_everything: 0
trainer:
  accelerator: gpu
  devices: -1
  strategy: auto
  precision: bf16-mixed
  max_epochs: 30
  log_every_n_steps: 10
  default_root_dir: runs/paper
  logger:
    class_path: lightning.pytorch.loggers.WandbLogger
    init_args:
      project: lightning_trav
      name: paper
      save_dir: null  # <default_root_dir>
      offline: true
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        dirpath: null  # <default_root_dir>/checkpoints
        monitor: val_loss
        mode: min
        save_top_k: 3
        save_last: true
        filename: "{epoch}-{val_loss:.4f}"
    - class_path: lightning_trav.predict_writer.TravPredictionWriter
      init_args:
        output_dir: null
model:
  class_path: lightning_trav.module.TravTask
  init_args:
    network:
      image_encoder: dinov3_vitl16_sat
      weights: weights/dinov3_vitl16_pretrain_sat493m.pth
      image_scale: 1
      fusion_stride: 4
      tile: 1024
      trav_coupling: true  # path logits add logit(T); false: heads share only F (models/network.py)
      decoder: unet  # heads at the LiDAR grid with a full-resolution LiDAR skip; bilinear: at 1/fusion_stride, resized
    loss:
      variant: D
      warmup_epochs: 3
    optimizer: adamw
    lr: 0.0003
    weight_decay: 0.0001
    scheduler: cosine
    warmup_steps: 200
    feature_cache: true
    feature_cache_dir: runs/paper/feature_cache
    feature_cache_gb: 48
    feature_cache_dtype: float16
    predict_tile: 1024
    predict_overlap: 128
data:
  class_path: lightning_trav.data.training.datamodule.TravDataModule
  init_args:
    scenes_root: data/scenes
    crop: 1024
    batch_size: 4
    num_workers: 8
    samples_per_epoch: 2000
    eval_samples_per_scene: 16
    window_stride: 128
