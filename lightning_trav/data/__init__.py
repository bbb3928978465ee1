"""Data: raw readers and rasterisers, prepare, synthetic worlds, scenes on disk, torch datasets.

Submodules that need torch (``dataset``, ``datamodule``) are imported explicitly, never here.
"""
