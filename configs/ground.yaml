# The ground model as extra LiDAR channels (an overlay on default.yaml; it holds only what differs):
#   python -m lightning_trav fit --config configs/default.yaml --config configs/ground.yaml
# The network reads the default stack (height .. valid, in that order: the loss's priors read it by
# position) and then the ground rasters `prepare` writes (data/channels.py GROUND_RASTERS). Every
# training, benchmark and robot scene must hold them (scenes prepared before the ground model are
# refused, naming the scene and the raster: rerun `prepare`). The channel list is recorded in the
# checkpoint and the ONNX metadata, so export and onboard feed the same stack.
trainer:
  default_root_dir: runs/ground
model:
  init_args:
    network:
      lidar_channels: [height, slope, inv_intensity, osm_road, osm_track, osm_path, osm_water, valid,
                       dtm, chm, canopy_cover, ground_slope, ground_step, ground_roughness, water_evidence]
