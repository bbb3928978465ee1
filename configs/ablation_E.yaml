# Ablation E: single head: corridor terms on T directly from all trajectories, no goal conditioning.
# An overlay on default.yaml (same data, schedule and checkpointing); it holds only what differs:
#   python -m lightning_trav fit --config configs/default.yaml --config configs/ablation_E.yaml \
#       --data.init_args.scenes_root DIR
# E differs from default.yaml in the loss and the single head only.
# `network` and `loss` are typed options, merged key by key onto default.yaml's
# (tests/trainers/test_ablation_configs.py checks the overlay and the merge).
trainer:
  default_root_dir: runs/ablation_E
  logger:
    init_args:
      name: ablation_E
model:
  init_args:
    network:
      single_head: true  # one head, no goal conditioning
    loss:
      variant: E
