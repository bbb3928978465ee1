"""Torch-free runtime shared by the benchmark, export/ and deploy/: the ONNX session, model metadata, costmap IO.

Nothing here imports torch, lightning, export/ or deploy/ (tests/test_layers.py checks it); the
submodules are imported where needed, so ``import lightning_trav.runtime`` needs no onnxruntime.
"""
