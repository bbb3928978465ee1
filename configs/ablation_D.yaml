# Ablation D: the full loss (default.yaml's loss and weights, on the paper's two heads).
# An overlay on default.yaml (same data, schedule and checkpointing); it holds only what differs:
#   python -m lightning_trav fit --config configs/default.yaml --config configs/ablation_D.yaml \
#       --data.init_args.scenes_root DIR
# A-D differ from each other only in the loss variant (trav_coupling: false, as in default.yaml).
# `network` and `loss` are typed options, merged key by key onto default.yaml's
# (tests/trainers/test_ablation_configs.py checks the overlay and the merge).
trainer:
  default_root_dir: runs/ablation_D
  logger:
    init_args:
      name: ablation_D
model:
  init_args:
    network:
      trav_coupling: false  # the paper's two heads (models/network.py); default.yaml has them too
    loss:
      variant: D
