"""A TravTask checkpoint to ONNX: export, onnx.checker, parity against torch (``lightning-trav export``).

Installed as ``lightning_trav_export``; it uses ``lightning_trav`` and nothing in ``lightning_trav`` uses it.
"""
