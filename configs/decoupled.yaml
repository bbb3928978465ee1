# T without the nnPU coupling (an overlay on default.yaml): the path head reads only the shared
# features F, so the corridor terms train F and the path head but send no gradient to T; T is
# trained by the anchors and priors of variant D alone (OSM tracks -> 1, driven cells -> 0.75,
# the LiDAR priors), on top of t_param: residual_prior. With the coupling (default.yaml) the path
# logits add logit(T), and nnPU's push down on the unlabeled cells (most of every crop) lowers T
# almost uniformly (docs/results.md, "Levers tried").
#   python -m lightning_trav fit --config configs/default.yaml --config configs/decoupled.yaml
trainer:
  default_root_dir: runs/decoupled
model:
  init_args:
    network:
      trav_coupling: false
