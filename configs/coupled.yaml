# The previous default recipe (until 2026-12-20), an overlay on default.yaml: the path logits add
# logit(T) (trav_coupling) and the anchors and priors ramp in over 3 epochs. Measured worse on an
# unseen world than the default (docs/results.md, "Levers tried": d_F@1 27.99 vs 27.51 m, d_F@K
# 26.38 vs 25.18 m, Spearman 0.65 vs 0.74, 3 seeds): nnPU's push on the unlabeled cells lowers T
# almost uniformly through the coupling.
#   python -m lightning_trav fit --config configs/default.yaml --config configs/coupled.yaml
trainer:
  default_root_dir: runs/coupled
model:
  init_args:
    network:
      trav_coupling: true
    loss:
      warmup_epochs: 3
