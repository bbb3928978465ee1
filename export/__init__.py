"""Checkpoint -> ONNX: export, parity and reduced-precision checks (torch)."""
