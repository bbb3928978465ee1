"""NetworkOptions: every option of ``build_network`` in one typed, validated dataclass.

LightningCLI/jsonargparse reads the dataclass fields, so ``fit --print_config`` lists every key
and a misspelt key or a value outside a ``Literal`` fails when the config is parsed. Python
callers pass a plain dict (``NetworkOptions.from_dict``); checkpoints keep the plain dict of
``as_kwargs`` (hparams must load with ``torch.load(weights_only=True)``). Torch-free.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any, Literal, get_args

from lightning_trav import InputError
from lightning_trav.data.channels import LIDAR_CHANNELS, OPTIONAL_CHANNELS, check_lidar_channels

Decoder = Literal["bilinear", "unet"]
DECODERS: tuple[str, ...] = get_args(Decoder)
TParam = Literal["free", "residual_prior"]
T_PARAMS: tuple[str, ...] = get_args(TParam)
WHERE = "model.network"  # the config path named in error messages


@dataclass
class NetworkOptions:
    """Options of the traversability network (``lightning_trav.models.network.build_network``).

    Attributes:
        image_encoder: "small_cnn" (CPU-trainable) or a DINOv3 variant ("dinov3_vitl16_sat", ...).
        weights: local .pth/.safetensors of a DINOv3 encoder (small_cnn takes none).
        fusion_stride: the imagery/LiDAR fusion runs at 1/fusion_stride of the LiDAR grid.
        image_scale: imagery pixels per LiDAR cell along each axis.
        single_head: no goal encoder; the path logits are T's logit (ablation E).
        tile: fixed tile side in LiDAR cells for export (DINOv3 defaults to 1024).
        feat_channels: channels of the fused features F (and of the LiDAR stream).
        goal_channels: channels of the start/goal encoding.
        n_refine: residual refinement blocks after the fusion.
        encoder_kwargs: extra encoder options (fpn_width, n_levels, timm sizes for tests).
        load_weights: False builds the architecture only (weights come from a checkpoint).
        trav_coupling: the path logits add softplus(a) * logit_T (the heads share more than F).
        decoder: "bilinear" predicts at the fusion grid and resizes the logits; "unet" upsamples F,
            joins the full-resolution LiDAR features and predicts both heads at the LiDAR grid.
        decoder_width: channels of the full-resolution decoder and heads ("unet" only).
        lidar_full_width: channels of the LiDAR stream's full-resolution stages (and of the U-Net
            decoder's skip); null: feat_channels. Narrower is faster to train (those stages are
            most of a step's arithmetic); a 1x1 conv at the fusion grid widens them to feat_channels.
        lidar_channels: the LiDAR input channels in order: the default stack
            (``data.channels.LIDAR_CHANNELS``), then any ground rasters (``OPTIONAL_CHANNELS``, e.g.
            configs/ground.yaml); null: the default stack. Scenes must hold every raster named.
        t_param: how T's logit is made. "free": the T head's output. "residual_prior":
            logit(clamp(P)) + the T head's output, P the LiDAR priors' blend computed inside the
            network and the head's last layer zero-initialised, so an untrained network's T is
            the priors map (models/prior_logit.py).
    """

    image_encoder: str = "small_cnn"
    weights: str | None = None
    fusion_stride: int = 4
    image_scale: int = 1
    single_head: bool = False
    tile: int | None = None
    feat_channels: int = 64
    goal_channels: int = 32
    n_refine: int = 2
    encoder_kwargs: dict[str, Any] | None = None
    load_weights: bool = True
    trav_coupling: bool = True
    decoder: Decoder = "unet"
    decoder_width: int = 32
    lidar_full_width: int | None = None
    lidar_channels: list[str] | None = None
    t_param: TParam = "free"

    def __post_init__(self) -> None:
        """Refuse a value of the wrong type or range, naming the key (a YAML string is not a bool)."""
        if not isinstance(self.image_encoder, str) or not self.image_encoder:
            _bad("image_encoder", self.image_encoder, "an encoder name")
        if self.weights is not None:
            if not isinstance(self.weights, str) and not hasattr(self.weights, "__fspath__"):
                _bad("weights", self.weights, "a file path or null")
            self.weights = str(self.weights)
        for key in ("single_head", "load_weights", "trav_coupling"):
            if not isinstance(getattr(self, key), bool):
                _bad(key, getattr(self, key), "true or false")
        for key in ("fusion_stride", "image_scale", "feat_channels", "goal_channels", "decoder_width"):
            if not _is_int(getattr(self, key)) or getattr(self, key) < 1:
                _bad(key, getattr(self, key), "a positive integer")
        if not _is_int(self.n_refine) or self.n_refine < 0:
            _bad("n_refine", self.n_refine, "an integer >= 0")
        if self.lidar_full_width is not None and (not _is_int(self.lidar_full_width) or self.lidar_full_width < 2):
            _bad("lidar_full_width", self.lidar_full_width, "an integer >= 2 or null")
        if self.tile is not None and (not _is_int(self.tile) or self.tile < 1):
            _bad("tile", self.tile, "a positive integer or null")
        if self.encoder_kwargs is not None and not isinstance(self.encoder_kwargs, dict):
            _bad("encoder_kwargs", self.encoder_kwargs, "a mapping or null")
        if self.decoder not in DECODERS:
            _bad("decoder", self.decoder, f"one of {list(DECODERS)}")
        if self.lidar_channels is None:
            self.lidar_channels = list(LIDAR_CHANNELS)  # recorded complete, whatever the default becomes
        elif isinstance(self.lidar_channels, str) or not all(isinstance(c, str) for c in self.lidar_channels):
            _bad("lidar_channels", self.lidar_channels, f"a list of channel names ({list(OPTIONAL_CHANNELS)} extra)")
        else:
            self.lidar_channels = list(check_lidar_channels(self.lidar_channels, f"{WHERE}.lidar_channels"))
        if self.t_param not in T_PARAMS:
            _bad("t_param", self.t_param, f"one of {list(T_PARAMS)}")

    @classmethod
    def from_dict(cls, options: NetworkOptions | dict[str, Any] | None) -> NetworkOptions:
        """Options from a config dict (or an instance, or None for the defaults); unknown keys are an InputError."""
        if isinstance(options, cls):
            return options
        options = dict(options or {})
        known = [f.name for f in fields(cls)]
        unknown = [k for k in options if k not in known]
        if unknown:
            raise InputError(f"{WHERE}: unknown key {unknown[0]!r} (known keys: {known})")
        return cls(**options)

    def as_kwargs(self) -> dict[str, Any]:
        """The plain dict of every option: build_network's kwargs and what a checkpoint stores."""
        out = asdict(self)
        if out["encoder_kwargs"] is not None:
            out["encoder_kwargs"] = dict(out["encoder_kwargs"])
        out["lidar_channels"] = list(out["lidar_channels"])
        return out


def _is_int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _bad(key: str, value: object, expected: str) -> None:
    raise InputError(f"{WHERE}.{key}: {value!r} is not {expected}")
