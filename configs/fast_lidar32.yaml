# A milder training-speed recipe than configs/fast.yaml: only the LiDAR stream's full-resolution
# stages narrowed to 32 channels (the decoder and heads keep 32), and the network held
# channels-last. Laid on default.yaml:
#   python -m lightning_trav fit --config configs/default.yaml --config configs/fast_lidar32.yaml
model:
  init_args:
    channels_last: true
    network:
      lidar_full_width: 32
