# configs/decoupled.yaml with the anchors and priors at full weight from the first step (an
# overlay on default.yaml): without the coupling they are T's only training signal, and the
# default 3-epoch ramp (warmup_epochs, from the t_param: free recipe, where T started far from
# the priors) leaves them at half weight on average over a short fit.
#   python -m lightning_trav fit --config configs/default.yaml --config configs/decoupled_w0.yaml
trainer:
  default_root_dir: runs/decoupled_w0
model:
  init_args:
    network:
      trav_coupling: false
    loss:
      warmup_epochs: 0
