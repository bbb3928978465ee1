# T starts as the LiDAR priors' map and training learns a correction (models/prior_logit.py):
#   python -m lightning_trav fit --config configs/default.yaml --config configs/residual_prior.yaml
# Measured against the default (t_param: free) on an unseen world: docs/results.md,
# "Learning must improve the map".
model:
  init_args:
    network:
      t_param: residual_prior
