# The faster training recipe (issue 22): the LiDAR stream's full-resolution stages 32 channels
# wide instead of 64 (a 1x1 conv widens them at the fusion grid) and the U-Net decoder and heads
# 16 instead of 32: those full-resolution convs are most of a step's arithmetic
# (benchmarks/bench_train_step.py --profile). Laid on default.yaml:
#   python -m lightning_trav fit --config configs/default.yaml --config configs/fast.yaml
model:
  init_args:
    network:
      lidar_full_width: 32
      decoder_width: 16
