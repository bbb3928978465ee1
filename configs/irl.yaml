# MaxEnt inverse RL in place of the paper's nnPU corridor terms (docs/irl.md); an overlay:
#   python -m lightning_trav fit --config configs/default.yaml --config configs/irl.yaml
# Same data, network and schedule as default.yaml; the anchors/priors of variant D stay.
trainer:
  default_root_dir: runs/irl
model:
  init_args:
    loss:
      objective: maxent_irl
