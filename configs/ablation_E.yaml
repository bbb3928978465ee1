# Ablation E: single head: corridor terms on T directly from all trajectories, no goal conditioning.
# An overlay on default.yaml (same data, schedule and checkpointing); it holds only what differs:
#   python -m lightning_trav fit --config configs/default.yaml --config configs/ablation_E.yaml \
#       --data.init_args.scenes_root DIR
# E differs from default.yaml in the loss and the single head only.
# `network` and `loss` are plain dicts, which a later --config replaces whole (not key by key),
# so both blocks are complete here; tests/trainers/test_ablation_configs.py checks that they
# equal default.yaml's but for the keys named above.
trainer:
  default_root_dir: runs/ablation_E
  logger:
    init_args:
      name: ablation_E
model:
  init_args:
    network:
      image_encoder: small_cnn
      image_scale: 2
      fusion_stride: 4
      single_head: true
    loss:
      variant: E
      warmup_epochs: 3
