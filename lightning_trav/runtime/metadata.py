"""The metadata embedded in an exported model's ONNX ``metadata_props`` (no torch: deploy reads it).

Every value is a string (ONNX stores string pairs); lists and dicts are JSON. ``ModelMeta`` is the
typed view both sides use, so the key names exist in exactly one place.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import MISSING, asdict, dataclass, field, fields

FORMAT = "lightning_trav.traversability/1"
INPUT_NAMES = ("image", "lidar", "start", "goal")
OUTPUT_NAMES = ("traversability", "path_logits")


@dataclass
class ModelMeta:
    """What a robot needs to feed the model and use its output, as stored in the ONNX file."""

    lidar_channels: list[str]  # order of the ``lidar`` input (lightning_trav.data.channels.LIDAR_CHANNELS)
    image_mean: list[float]  # normalisation applied INSIDE the graph to RGB in [0, 1]
    image_std: list[float]
    image_scale: int  # imagery pixels per LiDAR cell at the ``image`` input
    g_res: float | None  # LiDAR cell size (m) the model was trained at; None if unknown
    tile: int  # tile (LiDAR cells) the graph was exported / is meant to be run at
    fixed_tile: bool  # True: the graph only accepts tile x tile (DINOv3 RoPE); False: dynamic H, W
    multiple: int  # H and W must be multiples of this (encoder stride)
    opset: int
    exporter: str  # "dynamo" or "torchscript"
    precision: str = "fp32"  # fp32 | fp16 | int8
    training_config_hash: str = ""  # sha256 of the canonical JSON of the checkpoint hparams
    training_config: dict = field(default_factory=dict)
    version: str = ""  # lightning_trav version that exported the model
    parity_max_abs_diff: float | None = None  # measured vs torch on CPU at export
    reduced_precision_max_abs_diff: float | None = None  # vs the fp32 graph (fp16/int8 only)
    # hard-constraint thresholds (lightning_trav.runtime.constraints.Constraints.to_dict); {}: the
    # defaults (a model exported before they were recorded)
    constraints: dict = field(default_factory=dict)
    # the T-to-cost calibration for the planner (lightning_trav.runtime.calibration.Calibration.to_dict);
    # {}: none (C = 1 - T at the planner's length weight; a model exported before calibrations)
    calibration: dict = field(default_factory=dict)
    img_res: float | None = None  # imagery pixel size (m) at training (g_res / image_scale); None if unknown
    g_res_range: list[float] | None = None  # [min, max] training cell sizes (m); None: only g_res is known
    inputs: list[str] = field(default_factory=lambda: list(INPUT_NAMES))
    outputs: list[str] = field(default_factory=lambda: list(OUTPUT_NAMES))
    format: str = FORMAT

    def to_props(self) -> dict[str, str]:
        """String key/value pairs for ONNX metadata_props."""
        out = {}
        for k, v in asdict(self).items():
            out[k] = v if isinstance(v, str) else json.dumps(v)
        return out

    @classmethod
    def from_props(cls, props: dict[str, str], source: str = "model") -> ModelMeta:
        """Parse metadata_props; ValueError naming the missing or malformed key."""
        if props.get("format") != FORMAT:
            raise ValueError(f"{source}: not a lightning_trav model (metadata 'format' is {props.get('format')!r})")
        kw = {}
        for f in fields(cls):
            if f.name not in props:
                if f.default is not MISSING or f.default_factory is not MISSING:
                    continue  # optional key: the dataclass default applies
                raise ValueError(f"{source}: metadata key '{f.name}' missing")
            raw = props[f.name]
            if f.type == "str":
                kw[f.name] = raw
                continue
            try:
                kw[f.name] = json.loads(raw)
            except json.JSONDecodeError:
                raise ValueError(f"{source}: metadata key '{f.name}' is not valid JSON: {raw[:60]!r}") from None
        try:
            return cls(**kw)
        except TypeError as exc:
            raise ValueError(f"{source}: metadata incomplete ({exc})") from None


def config_hash(config: dict) -> str:
    """sha256 of a config's canonical JSON (sorted keys; non-JSON values by their str())."""
    blob = json.dumps(config, sort_keys=True, default=str, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()
