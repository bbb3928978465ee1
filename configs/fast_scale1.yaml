# configs/fast.yaml with the imagery encoded at 1 pixel per LiDAR cell (default.yaml: 2), a
# quarter of the image encoder's pixels. Laid on default.yaml:
#   python -m lightning_trav fit --config configs/default.yaml --config configs/fast_scale1.yaml
model:
  init_args:
    network:
      lidar_full_width: 32
      decoder_width: 16
      image_scale: 1
