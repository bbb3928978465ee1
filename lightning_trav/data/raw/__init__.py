"""Reading raw files: LiDAR (LAS/LAZ) and its rasters, orthophotos, OSM, GPS traces."""
