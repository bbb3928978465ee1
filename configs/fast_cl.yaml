# configs/fast.yaml with the network held channels-last (NHWC), the fastest fp32 training recipe
# measured on this CPU (benchmarks/bench_train_step.py: 2.3x the default's steps per CPU second).
# Laid on default.yaml:
#   python -m lightning_trav fit --config configs/default.yaml --config configs/fast_cl.yaml
model:
  init_args:
    channels_last: true
    network:
      lidar_full_width: 32
      decoder_width: 16
