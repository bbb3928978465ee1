"""The onnxruntime session of an exported model: explicit options, metadata check, input check (no torch)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import onnxruntime as ort

from lightning_trav import InputError
from lightning_trav.runtime.metadata import INPUT_NAMES, ModelMeta

GRAPH_OPT = {
    "disable": ort.GraphOptimizationLevel.ORT_DISABLE_ALL,
    "basic": ort.GraphOptimizationLevel.ORT_ENABLE_BASIC,
    "extended": ort.GraphOptimizationLevel.ORT_ENABLE_EXTENDED,
    "all": ort.GraphOptimizationLevel.ORT_ENABLE_ALL,
}


def session_options(
    intra_threads: int | None = None, inter_threads: int = 1, graph_opt: str = "all"
) -> ort.SessionOptions:
    """SessionOptions with every knob set explicitly (defaults: all cores, sequential, full optimisation)."""
    so = ort.SessionOptions()
    so.intra_op_num_threads = int(intra_threads or os.cpu_count() or 1)
    so.inter_op_num_threads = int(inter_threads)
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL  # one graph, one stream: parallelism is intra-op
    if graph_opt not in GRAPH_OPT:
        raise InputError(f"graph optimisation level: '{graph_opt}' is not one of {sorted(GRAPH_OPT)}")
    so.graph_optimization_level = GRAPH_OPT[graph_opt]
    so.log_severity_level = 3  # errors only: warnings about unused initialisers are noise on a robot
    return so


def _graph_with_outputs(path: Path, outputs: tuple[str, ...]) -> bytes:
    """The serialised graph of ``path`` reduced to ``outputs`` (``subgraph.keep_outputs``)."""
    import onnx  # only here: a session of the whole graph needs onnxruntime alone

    from lightning_trav.runtime.subgraph import keep_outputs

    try:
        model = onnx.load(str(path))
        return keep_outputs(model, outputs).SerializeToString()
    except ValueError as exc:
        raise InputError(f"{path}: {exc}") from None
    except Exception as exc:  # noqa: BLE001 - onnx raises DecodeError/... for corrupt files
        msg = str(exc).splitlines()[0][:160] if str(exc) else type(exc).__name__
        raise InputError(f"{path}: not a loadable ONNX model ({msg})") from None


# What a costmap reads of the graph: a session of only these outputs skips the goal branch
# (runtime/subgraph.py; 19 % of the CPU per tile, docs/inference_speed.md).
MAP_OUTPUTS = ("traversability",)


class ModelSession:
    """An exported traversability model under onnxruntime, with its metadata and input checks."""

    def __init__(
        self,
        path: str | Path,
        *,
        providers: tuple[str, ...] = ("CPUExecutionProvider",),
        intra_threads: int | None = None,
        inter_threads: int = 1,
        graph_opt: str = "all",
        outputs: tuple[str, ...] | None = None,
    ) -> None:
        """Load ``path``; ``outputs`` (e.g. ``("traversability",)``) keeps only the nodes they need.

        A map needs only T: without ``outputs`` onnxruntime also runs the goal branch for
        ``path_logits`` on every tile, whatever ``run`` fetches (runtime/subgraph.py).
        """
        self.path = Path(path)
        if not self.path.is_file():
            raise InputError(f"{self.path}: model file not found")
        missing = [p for p in providers if p not in ort.get_available_providers()]
        if missing:
            raise InputError(
                f"{self.path}: execution provider(s) {missing} not available; have {ort.get_available_providers()}"
            )
        try:
            self.session = ort.InferenceSession(
                str(self.path) if outputs is None else _graph_with_outputs(self.path, outputs),
                sess_options=session_options(intra_threads, inter_threads, graph_opt),
                providers=list(providers),
            )
        except Exception as exc:  # noqa: BLE001 - onnxruntime raises Fail/InvalidProtobuf/... for corrupt files
            msg = str(exc).splitlines()[0][:160] if str(exc) else type(exc).__name__
            raise InputError(f"{self.path}: not a loadable ONNX model ({msg})") from None
        props = dict(self.session.get_modelmeta().custom_metadata_map)
        try:
            self.meta = ModelMeta.from_props(props, source=str(self.path))
        except ValueError as exc:
            raise InputError(str(exc)) from None
        self.input_names = [i.name for i in self.session.get_inputs()]
        self.output_names = [o.name for o in self.session.get_outputs()]
        for name in ("image", "lidar"):
            if name not in self.input_names:
                raise InputError(f"{self.path}: graph has no input '{name}' (inputs: {self.input_names})")
        if "traversability" not in self.output_names:
            raise InputError(f"{self.path}: graph has no output 'traversability' (outputs: {self.output_names})")
        self._dtype = {i.name: (np.float16 if "float16" in i.type else np.float32) for i in self.session.get_inputs()}

    def check_inputs(self, image: np.ndarray, lidar: np.ndarray) -> None:
        """InputError when a batch does not match the model's metadata (channels, scale, tile)."""
        m = self.meta
        if lidar.ndim != 4 or lidar.shape[1] != len(m.lidar_channels):
            raise InputError(
                f"{self.path}: lidar input has shape {lidar.shape}; "
                f"the model expects (B, {len(m.lidar_channels)}, H, W) "
                f"with channels {m.lidar_channels}"
            )
        h, w = lidar.shape[2:]
        if image.ndim != 4 or image.shape[1] != 3 or image.shape[2:] != (h * m.image_scale, w * m.image_scale):
            raise InputError(
                f"{self.path}: image input has shape {image.shape}; the model expects (B, 3, {h * m.image_scale}, "
                f"{w * m.image_scale}) (image_scale {m.image_scale})"
            )
        if m.fixed_tile and (h, w) != (m.tile, m.tile):
            raise InputError(f"{self.path}: this model only runs on {m.tile}x{m.tile} tiles, got {h}x{w}")
        if h % m.multiple or w % m.multiple:
            raise InputError(f"{self.path}: tile {h}x{w} is not a multiple of the model stride {m.multiple}")

    def run(
        self, image: np.ndarray, lidar: np.ndarray, start: np.ndarray | None = None, goal: np.ndarray | None = None
    ) -> dict[str, np.ndarray]:
        """All outputs for one batch; missing start/goal heatmaps are zeros (no route conditioning)."""
        self.check_inputs(image, lidar)
        b, _, h, w = lidar.shape
        feeds = {"image": image, "lidar": lidar}
        for name, hm in (("start", start), ("goal", goal)):
            if name in self.input_names:
                feeds[name] = np.zeros((b, 1, h, w), np.float32) if hm is None else hm
        feeds = {k: np.ascontiguousarray(v, dtype=self._dtype[k]) for k, v in feeds.items()}
        outs = self.session.run(None, feeds)  # every output the session's graph has
        return {k: np.asarray(v, dtype=np.float32) for k, v in zip(self.output_names, outs)}

    def traversability(self, image: np.ndarray, lidar: np.ndarray) -> np.ndarray:
        """``run_fn`` for :func:`lightning_trav.inference.tiled_predict`: (1, 1, h, w) traversability."""
        return self.run(image, lidar)["traversability"]


__all__ = ["INPUT_NAMES", "MAP_OUTPUTS", "ModelSession", "session_options"]
