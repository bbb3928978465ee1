# The default without the coupling but with the paper's 3-epoch ramp of the anchors and priors (an
# overlay on default.yaml; the lever `decoupled` of docs/results.md, "Levers tried": d_F@1 27.28 m,
# d_F@K 25.67 m over 3 seeds, against the default's 27.51 / 25.18 m).
#   python -m lightning_trav fit --config configs/default.yaml --config configs/decoupled.yaml
trainer:
  default_root_dir: runs/decoupled
model:
  init_args:
    network:
      trav_coupling: false
    loss:
      warmup_epochs: 3
