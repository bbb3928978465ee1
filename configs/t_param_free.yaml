# The recipe before t_param residual_prior became the default: T's logit is the T head's output,
# so the untrained T is ~0.55 everywhere and the priors enter only as weak loss targets.
#   python -m lightning_trav fit --config configs/default.yaml --config configs/t_param_free.yaml
model:
  init_args:
    network:
      t_param: free
