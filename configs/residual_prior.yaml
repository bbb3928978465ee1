# T starts as the LiDAR priors' map and training learns a correction (models/prior_logit.py).
# Now the default (configs/default.yaml); kept as the overlay the measurement against t_param: free
# was made with (docs/results.md, "Learning must improve the map"):
#   python -m lightning_trav fit --config configs/default.yaml --config configs/residual_prior.yaml
model:
  init_args:
    network:
      t_param: residual_prior
