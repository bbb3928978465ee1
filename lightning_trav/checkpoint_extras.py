"""What a training checkpoint records besides weights, and weights-only initialisation from one.

* ``checkpoint["grid"]``: the LiDAR cell sizes the model was trained at (``g_res``, the median
  over the training scenes, and ``g_res_range`` [min, max], metres), the imagery resolution it
  saw (``img_res`` = g_res / image_scale) and ``image_scale``. The exporter writes it into the
  ONNX metadata, and onboard refuses a scene whose cell size lies outside the trained range.
* :func:`load_init_weights`: the network of a TravTask checkpoint, weights only (no optimiser,
  epoch or schedule), strict about the architecture: the fine-tuning half of pretrain/fine-tune.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from lightning_trav import InputError
from lightning_trav.data.scene import read_meta

GRID_KEY = "grid"  # checkpoint key the exporter reads


def training_grid(scene_dirs: Sequence[str | Path], image_scale: int) -> dict:
    """``{"g_res", "g_res_range", "img_res", "image_scale"}`` of the training scenes.

    The method sets each scene's cell size from its point density (>= 15 points a cell), so
    training scenes differ in ``g_res``; the model has seen terrain at the recorded range of
    cell sizes, and a robot scene outside it is refused (per-cell slopes, steps and widths scale
    with the cell). ``g_res`` is the median.
    """
    dirs = [Path(d) for d in scene_dirs]
    if not dirs:
        raise InputError("training split: no scenes to record the grid from")
    sizes = sorted(float(read_meta(d).g_res) for d in dirs)
    g_res = float(np.median(sizes))
    scale = int(image_scale)
    return {"g_res": g_res, "g_res_range": [sizes[0], sizes[-1]], "img_res": g_res / scale, "image_scale": scale}


def load_init_weights(net, path: str | Path) -> dict | None:
    """Copy the network weights of a TravTask checkpoint into ``net`` (weights-only read, strict).

    A checkpoint saved without a frozen image backbone keeps ``net``'s own backbone (it was
    read from the weights file the config names). Returns the checkpoint's ``grid`` (None when
    it records none), for the caller to compare with the grid it trains on.
    """
    from lightning_trav.models.network import STATE_PREFIX, _load_checkpoint  # the one checkpoint reader
    from lightning_trav.models.state_dict import state_dict_mismatch

    path = Path(path)
    ckpt = _load_checkpoint(path, trusted=False)
    if not isinstance(ckpt, dict) or "state_dict" not in ckpt:
        raise InputError(f"{path}: model.init_weights is not a Lightning checkpoint (no state_dict)")
    state = {k[len(STATE_PREFIX):]: v for k, v in ckpt["state_dict"].items() if k.startswith(STATE_PREFIX)}
    if not state:
        raise InputError(f"{path}: model.init_weights holds no network weights ('{STATE_PREFIX}*' keys)")
    own = net.state_dict()
    if not any(k.startswith("image_encoder.backbone.") for k in state):
        state.update({k: v for k, v in own.items() if k.startswith("image_encoder.backbone.")})
    detail = state_dict_mismatch(own, state)
    if detail:
        theirs = (ckpt.get("hyper_parameters") or {}).get("network")
        raise InputError(f"{path}: model.init_weights does not fit the configured network ({detail}); "
                         f"it was trained with network={theirs}")
    net.load_state_dict(state, strict=True)
    grid = ckpt.get(GRID_KEY)
    return dict(grid) if isinstance(grid, dict) else None


def grid_mismatch(pretrained: dict | None, training: dict | None) -> str:
    """'' when two recorded grids share the median g_res and image_scale (or either is unknown), else what differs."""
    if not pretrained or not training:
        return ""
    diff = [f"{k} {pretrained.get(k)} vs {training.get(k)}" for k in ("g_res", "image_scale")
            if pretrained.get(k) is not None and training.get(k) is not None
            and abs(float(pretrained[k]) - float(training[k])) > 1e-6 * abs(float(training[k]))]
    return ", ".join(diff)


def training_split_of(ckpt: dict) -> dict:
    """The data options a checkpoint's fit split its scenes with (``datamodule_hyper_parameters``), {} if none.

    Keys: ``scenes_root``, ``split_file``, ``seed``, ``val_fraction``, ``test_fraction`` (those recorded).
    """
    dm = ckpt.get("datamodule_hyper_parameters") if isinstance(ckpt, dict) else None
    if not isinstance(dm, Mapping):
        return {}
    return {k: dm[k] for k in ("scenes_root", "split_file", "seed", "val_fraction", "test_fraction") if k in dm}


def write_calibration(path: str | Path, calibration, out: str | Path | None = None) -> Path:
    """Record ``calibration`` (a ``runtime.calibration.Calibration``) in a checkpoint, atomically.

    Reads ``path`` weights-only and writes it back (or to ``out``) with
    ``checkpoint["calibration"]`` set: beside the hparams, not in them, because Lightning passes
    the hparams to the module's ``__init__``. Nothing else in the file changes.
    """
    import torch

    from lightning_trav.geo.raster_io import atomic_path
    from lightning_trav.models.network import _load_checkpoint  # the one checkpoint reader
    from lightning_trav.runtime.calibration import CHECKPOINT_KEY

    path = Path(path)
    ckpt = _load_checkpoint(path, trusted=False)
    if not isinstance(ckpt, dict) or "state_dict" not in ckpt:
        raise InputError(f"{path}: not a Lightning checkpoint (no state_dict)")
    ckpt[CHECKPOINT_KEY] = calibration.to_dict()
    dest = Path(out) if out is not None else path
    with atomic_path(dest) as tmp:
        torch.save(ckpt, tmp)
    return dest
