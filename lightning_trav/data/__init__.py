"""Data, by job; the scene format (``scene``, ``channels``) is the contract between them.

- ``raw``: reading raw files (LAS/LAZ and its rasters, orthophotos, OSM, GPS traces);
- ``ground``: the ground model from the LiDAR points (ground filter, terrain, vegetation, water);
- ``prepare``: the pipeline from raw files to one co-registered scene per stem, with its site;
- ``training``: scenes to torch datasets (windows, splits, heat maps, feature caches).

Submodules that need torch (``training.dataset``, ``training.datamodule``) are imported
explicitly, never here.
"""
