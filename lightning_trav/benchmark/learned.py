"""The learned costmap: a trained model (Lightning ``.ckpt`` or exported ``.onnx``) over a scene.

Cost = 1 - traversability under the model's recorded calibration (``runtime/calibration.py``:
(1 - T)^gamma, planned at its length weight; none recorded: 1 - T), predicted over the whole
scene by the shared tiled inference (:func:`lightning_trav.inference.tiled_predict`) so the
benchmark sees the map the robot would.
A checkpoint runs under torch (imported here, lazily: the rest of the benchmark has no torch);
an ONNX file runs under onnxruntime through ``lightning_trav.runtime.session.ModelSession``.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from lightning_trav import InputError
from lightning_trav.data.channels import build_lidar_stack
from lightning_trav.data.scene import Scene
from lightning_trav.inference import tiled_predict
from lightning_trav.runtime.calibration import CHECKPOINT_KEY as CALIBRATION_KEY
from lightning_trav.runtime.calibration import IDENTITY, Calibration
from lightning_trav.runtime.constraints import Constraints, cost_from_traversability
from lightning_trav.runtime.tiling import tile_and_overlap

DEFAULT_TILE = 512


def parse_model_spec(spec: str) -> tuple[str, Path]:
    """``PATH`` or ``NAME=PATH`` -> (method name, path); the default name is ``learned``."""
    name, sep, path = spec.partition("=")
    if not sep or any(ch in name for ch in "/\\") or not name:
        return "learned", Path(spec)
    return name, Path(path)


def model_imagery(scene: Scene, scale: int) -> np.ndarray:
    """Scene imagery at ``scale`` pixels per LiDAR cell (uint8 untouched when it already matches)."""
    if scene.rgb.size == 0:
        raise InputError(f"{scene.path}: the learned costmap needs the scene imagery (rgb.tif)")
    if int(scene.meta.img_factor) == int(scale):
        return scene.rgb
    from lightning_trav.data.channels import rgb_to_float
    from lightning_trav.data.training.dataset import resample_imagery  # the training-time resampling

    h, w = scene.grid.shape
    return resample_imagery(rgb_to_float(scene.rgb), (h * scale, w * scale)).numpy()


class LearnedCostmap:
    """Costmaps from one trained model; the model is loaded on first use."""

    kind = "learned"

    def __init__(self, path: str | Path, name: str = "learned", tile: int | None = None, overlap: int | None = None,
                 calibrated: bool = True):
        """``calibrated`` False: score 1 - T at the run's length weight, whatever the model records."""
        self.path = Path(path)
        self.name = name
        if self.path.suffix not in (".ckpt", ".onnx"):
            raise InputError(f"{self.path}: model must be a Lightning checkpoint (.ckpt) or an ONNX file (.onnx)")
        if not self.path.is_file():
            raise InputError(f"{self.path}: model file not found")
        self.tile = tile
        self.overlap = overlap
        self._run: Callable | None = None
        self._info: dict = {}
        self._constraints: Constraints | None = None
        self.calibrated = calibrated
        self._calibration: Calibration = IDENTITY

    def load(self) -> None:
        """Load the model now (the CLI does, so a bad file fails before the long sweep)."""
        self._load()

    def _load(self) -> None:
        if self._run is not None:
            return
        if self.path.suffix == ".onnx":
            from lightning_trav.runtime.session import MAP_OUTPUTS, ModelSession

            sess = ModelSession(self.path, outputs=MAP_OUTPUTS)
            m = sess.meta
            self._run = sess.traversability
            self._info = {"image_scale": int(m.image_scale), "tile": int(m.tile),
                          "fixed_tile": bool(m.fixed_tile), "multiple": int(m.multiple),
                          "lidar_channels": tuple(m.lidar_channels)}
            if m.constraints:
                self._constraints = Constraints.from_dict(m.constraints, f"{self.path}: metadata constraints")
            self._calibration = Calibration.from_dict(m.calibration, f"{self.path}: metadata calibration")
            return
        import torch

        from lightning_trav.models.network import _load_checkpoint, network_from_checkpoint

        raw = _load_checkpoint(self.path, trusted=False)  # read once: the calibration is beside the hparams
        try:
            net, hparams = network_from_checkpoint(self.path, loaded=raw)
        except (RuntimeError, KeyError, OSError, ValueError) as exc:
            raise InputError(f"{self.path}: cannot load the checkpoint ({str(exc).splitlines()[0][:160]})") from None
        self._calibration = Calibration.from_dict(raw.get(CALIBRATION_KEY), f"{self.path}: checkpoint calibration")
        net = net.eval().cpu()
        if (hparams or {}).get("constraints"):
            self._constraints = Constraints.from_dict(hparams["constraints"], f"{self.path}: hparams constraints")

        def run(image: np.ndarray, lidar: np.ndarray) -> np.ndarray:
            with torch.inference_mode():
                out = net(torch.from_numpy(image), torch.from_numpy(lidar))
            return out["traversability"].float().numpy()

        fixed = getattr(net, "fixed_tile", None)
        self._run = run
        self._info = {"image_scale": int(getattr(net, "image_scale", 1)), "tile": int(fixed or DEFAULT_TILE),
                      "fixed_tile": fixed is not None, "multiple": int(getattr(net, "size_multiple", 32)),
                      "lidar_channels": tuple(net.lidar_channels)}

    @property
    def constraints(self) -> Constraints | None:
        """The hard-constraint thresholds the model records (ONNX metadata or checkpoint hparams), if any."""
        self._load()
        return self._constraints

    @property
    def calibration(self) -> Calibration:
        """The T-to-cost calibration this row applies: the model's (identity if none, or not ``calibrated``)."""
        self._load()
        return self._calibration if self.calibrated else IDENTITY

    def planner_settings(self, base, given_length_weight: float | None = None):
        """``base`` planner settings at this model's calibrated length weight (``given_length_weight``: the flag's)."""
        return self.calibration.settings(base, given_length_weight)

    def traversability(self, scene: Scene, progress: bool = False) -> np.ndarray:
        """Predicted traversability (H, W) float32 in [0, 1] on the scene grid."""
        self._load()
        info = self._info
        image = model_imagery(scene, info["image_scale"])
        lidar = build_lidar_stack(scene.rasters, scene.meta.height_offset, info["lidar_channels"], str(scene.path))
        asked = None if info["fixed_tile"] else self.tile  # --tile applies to dynamic models only
        tile, overlap = tile_and_overlap(info["tile"] or DEFAULT_TILE, info["fixed_tile"], asked, self.overlap,
                                         str(self.path))
        return tiled_predict(
            self._run, image, lidar, info["image_scale"], tile=tile, overlap=overlap,
            fixed_tile=info["fixed_tile"], multiple=info["multiple"], progress=progress,
        )

    def costmap(self, scene: Scene) -> np.ndarray:
        """Calibrated cost (1 - T)^gamma as float64, before the hard constraints (the runner applies them to all)."""
        return cost_from_traversability(self.traversability(scene), self.calibration)
