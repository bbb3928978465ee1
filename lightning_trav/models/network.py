"""TravNet: the dual-stream traversability network, its factory and checkpoint loading.

Data flow (H x W LiDAR cells, fusion grid h = H / fusion_stride)::

    image (B,3,H*s,W*s) -> encoder.encode -> [cacheable feats] -> encoder.decode -> (B,C,h,w) --+
    lidar (B,C,H,W) -> LidarCNN.full_resolution -> (B,C,H,W) -> pool -> (B,C,h,w) -> SpatialFiLM
        -> Refinement -> F (B,C,h,w)

    decoder "bilinear": trav head(F) -> logit_T --(bilinear)--> sigmoid -> traversability
                        path head([F, goal_encoder(start, goal)]) + softplus(a) * logit_T --(bilinear)--> path_logits
    decoder "unet":     D = UNetDecoder(F, LiDAR features at H x W), the heads run at the LiDAR grid:
                        trav head(D) -> logit_T -> sigmoid -> traversability
                        path head([D, goal features resized to H x W]) + softplus(a) * logit_T -> path_logits

The fusion and refinement stay at the coarse grid (cheap); the U-Net decoder adds the
full-resolution LiDAR features back so that features one to three cells wide (streams,
ditches, pond rims) reach T instead of being averaged away by the pooling and the resize.

The traversability branch never sees start/goal (the decoder's skip is LiDAR only), so T is
goal-agnostic by construction. With ``trav_coupling`` the path logits add T's logit with a
learnable weight kept positive (softplus): people drive where it is traversable, so the
corridor terms raise T on driven corridors and lower it on ground nobody drives, with a fixed
sign (a plain input channel could be used with either sign and invert T). Without it the heads
share only F. With ``single_head`` (ablation E) there is no goal encoder and ``path_logits`` is
T's logit. With ``t_param="residual_prior"`` T's logit is logit(P) + the T head's output (P the
LiDAR priors' blend, models/prior_logit.py; the head's last layer starts at zero), and the
coupling adds the same full logit. Measured comparisons of these options: docs/results_network.md.
"""

from __future__ import annotations

import math
import pickle
import re
import warnings
from pathlib import Path
from typing import Any

import torch
from torch import nn

from lightning_trav import InputError
from lightning_trav.data.channels import LIDAR_CHANNELS
from lightning_trav.models.decoder import UNetDecoder
from lightning_trav.models.film import Refinement, SpatialFiLM
from lightning_trav.models.goal_encoder import GoalEncoder
from lightning_trav.models.heads import Head, upsample
from lightning_trav.models.image_encoders import ImageEncoder, build_image_encoder
from lightning_trav.models.lidar_cnn import LidarCNN
from lightning_trav.models.options import DECODERS, T_PARAMS, NetworkOptions
from lightning_trav.models.prior_logit import PriorLogit
from lightning_trav.models.state_dict import state_dict_mismatch

STATE_PREFIX = "net."  # TravTask stores the network as ``self.net``
HPARAMS_KEY = "network"  # TravTask saves build_network's kwargs under hparams["network"]


class TravNet(nn.Module):
    """Dual-stream network; see the module docstring.

    Build it with ``build_network``: the options' defaults and checks live in ``NetworkOptions``.
    """

    def __init__(
        self,
        image_encoder: ImageEncoder,
        *,
        fusion_stride: int,
        image_scale: int,
        single_head: bool,
        feat_channels: int,
        goal_channels: int,
        lidar_width: int,
        n_refine: int,
        trav_coupling: bool,
        decoder: str,
        decoder_width: int,
        fixed_tile: int | None = None,
        lidar_channels: tuple[str, ...] = LIDAR_CHANNELS,
        t_param: str = "free",
        lidar_full_width: int | None = None,
    ) -> None:
        super().__init__()
        if not isinstance(trav_coupling, bool):  # a YAML "false" string would read as True
            raise TypeError(f"trav_coupling must be a bool, got {trav_coupling!r}")
        if decoder not in DECODERS:
            raise ValueError(f"decoder must be one of {list(DECODERS)}, got {decoder!r}")
        if t_param not in T_PARAMS:
            raise ValueError(f"t_param must be one of {list(T_PARAMS)}, got {t_param!r}")
        if lidar_width != feat_channels:
            raise ValueError(
                "lidar_width must equal feat_channels (FiLM modulates the LiDAR features)"
            )
        self.image_encoder = image_encoder
        self.lidar_channels = tuple(lidar_channels)  # the ``lidar`` input's order (export records it)
        full_width = lidar_width if lidar_full_width is None else int(lidar_full_width)
        self.lidar = LidarCNN(self.lidar_channels, full_width, fusion_stride, out_channels=lidar_width)
        self.film = SpatialFiLM(feat_channels, feat_channels, hidden=feat_channels)
        self.refine = Refinement(feat_channels, n_refine)
        self.decoder_name = decoder
        # The heads read F at the fusion grid, or the decoder's features at the LiDAR grid.
        head_in = feat_channels
        if decoder == "unet":
            self.decoder = UNetDecoder(feat_channels, full_width, decoder_width)
            head_in = decoder_width
        self.trav_head = Head(head_in, hidden=head_in)
        self.t_param = t_param
        if t_param == "residual_prior":
            # delta starts at 0: the untrained T is the priors map, training learns the correction.
            self.prior_logit = PriorLogit()
            nn.init.zeros_(self.trav_head.out.weight)
            nn.init.zeros_(self.trav_head.out.bias)
        self.single_head = single_head
        if not single_head:
            self.goal_encoder = GoalEncoder(goal_channels, fusion_stride)
            self.path_head = Head(head_in + goal_channels, hidden=head_in)
            if trav_coupling:
                # softplus(0.5413) = 1: path logits start as head + T's logit (module docstring).
                self.trav_to_path = nn.Parameter(torch.tensor(0.5413))
        self.trav_coupling = trav_coupling and not single_head
        self.fusion_stride = int(fusion_stride)
        self.image_scale = int(image_scale)
        self.fixed_tile = fixed_tile if fixed_tile is not None else image_encoder.fixed_tile
        # H must be a multiple of this: the fusion stride, and imagery sides of patch multiples.
        pm = image_encoder.pixel_multiple
        self.size_multiple = math.lcm(self.fusion_stride, pm // math.gcd(pm, self.image_scale))

    @property
    def image_encoder_frozen(self) -> bool:
        """True when ``encode_image`` has no trainable parameters (its output may be cached)."""
        return bool(self.image_encoder.frozen)

    @property
    def encoder_id(self) -> str:
        """Architecture + weights identity of the imagery encoder (feature-cache key)."""
        return self.image_encoder.encoder_id

    @property
    def image_mean(self) -> torch.Tensor:
        """(1,3,1,1) normalisation mean applied inside the model."""
        return self.image_encoder.mean

    @property
    def image_std(self) -> torch.Tensor:
        """(1,3,1,1) normalisation std applied inside the model."""
        return self.image_encoder.std

    def encode_image(self, image: torch.Tensor) -> torch.Tensor:
        """(B,3,H*s,W*s) in [0,1] -> backbone features (cache them when the encoder is frozen)."""
        return self.image_encoder.encode(image)

    def check_inputs(self, image: torch.Tensor | None, lidar: torch.Tensor) -> None:
        """Raise ValueError with the expected shapes when image/lidar do not fit this network."""
        n = len(self.lidar_channels)
        if lidar.ndim != 4 or lidar.shape[1] != n:
            raise ValueError(f"lidar must be (B,{n},H,W) with channels {list(self.lidar_channels)}, "
                             f"got {tuple(lidar.shape)}")
        h, w = lidar.shape[-2:]
        if h % self.size_multiple or w % self.size_multiple:
            raise ValueError(f"lidar H, W must be multiples of {self.size_multiple}, got {h}x{w}")
        if image is not None:
            want = (h * self.image_scale, w * self.image_scale)
            if tuple(image.shape[-2:]) != want or image.shape[1] != 3:
                raise ValueError(
                    f"image must be (B,3,{want[0]},{want[1]}) for lidar {h}x{w} "
                    f"at image_scale={self.image_scale}, got {tuple(image.shape)}"
                )

    def forward(
        self,
        image: torch.Tensor | None,
        lidar: torch.Tensor,
        start: torch.Tensor | None = None,
        goal: torch.Tensor | None = None,
        image_feats: torch.Tensor | None = None,
    ) -> dict[str, torch.Tensor]:
        """-> dict(traversability (B,1,H,W) in [0,1], path_logits (B,1,H,W)) at the LiDAR grid."""
        if not (torch.jit.is_tracing() or torch.compiler.is_compiling()):
            self.check_inputs(image if image_feats is None else None, lidar)
        h_full, w_full = lidar.shape[-2], lidar.shape[-1]
        fused_size = (h_full // self.fusion_stride, w_full // self.fusion_stride)
        feats = self.encode_image(image) if image_feats is None else image_feats
        img = self.image_encoder.decode(feats, fused_size)
        lidar_full = self.lidar.full_resolution(lidar)
        f = self.refine(self.film(self.lidar.pool(lidar_full), img))
        full = self.decoder_name == "unet"
        if full:
            f = self.decoder(f, lidar_full)
        # "unet": the heads run at the LiDAR grid; "bilinear": at the fusion grid, then resized.
        t_head = self.trav_head.logits(f)
        t_logit = t_head if full else upsample(t_head, (h_full, w_full))
        p_logit = self.prior_logit(lidar) if self.t_param == "residual_prior" else None
        if p_logit is not None:
            t_logit = t_logit + p_logit
        trav = torch.sigmoid(t_logit)
        if self.single_head:
            return {"traversability": trav, "path_logits": t_logit}
        zeros = lidar[:, :1] * 0.0
        start = zeros if start is None else start
        goal = zeros if goal is None else goal
        g = self.goal_encoder(start, goal)
        if full:
            g = upsample(g, (h_full, w_full))
        path = self.path_head.logits(torch.cat([f, g], dim=1))
        if self.trav_coupling:
            path = path + nn.functional.softplus(self.trav_to_path) * t_head
        if not full:
            path = upsample(path, (h_full, w_full))
        if self.trav_coupling and p_logit is not None:
            # The coupling reads T's full logit; P is at the LiDAR grid, so it joins after the resize.
            path = path + nn.functional.softplus(self.trav_to_path) * p_logit
        return {"traversability": trav, "path_logits": path}


def build_network(image_encoder: str = "small_cnn", **options: Any) -> TravNet:
    """Build TravNet from plain config values (what TravTask saves under hparams['network']).

    The keys, their types and defaults are the fields of ``NetworkOptions`` (models/options.py);
    an unknown key or a bad value is an InputError naming it. ``load_weights=False`` builds the
    architecture only (the weights then come from a training checkpoint).
    """
    return network_from_options(NetworkOptions.from_dict({"image_encoder": image_encoder, **options}))


def network_from_options(opts: NetworkOptions) -> TravNet:
    """Build TravNet from validated options."""
    kw = dict(opts.encoder_kwargs or {})
    if opts.image_encoder == "small_cnn":
        if opts.weights is not None:
            raise InputError(f"{opts.weights}: small_cnn trains from scratch and takes no weights file")
        kw.setdefault("out_channels", opts.feat_channels)
    else:
        kw.update(weights=opts.weights, out_channels=opts.feat_channels, require_weights=opts.load_weights)
    if opts.tile is not None:
        kw["fixed_tile"] = opts.tile
    encoder = build_image_encoder(opts.image_encoder, **kw)
    return TravNet(
        encoder,
        fusion_stride=opts.fusion_stride,
        image_scale=opts.image_scale,
        single_head=opts.single_head,
        feat_channels=opts.feat_channels,
        goal_channels=opts.goal_channels,
        lidar_width=opts.feat_channels,
        n_refine=opts.n_refine,
        trav_coupling=opts.trav_coupling,
        decoder=opts.decoder,
        decoder_width=opts.decoder_width,
        lidar_channels=tuple(opts.lidar_channels),
        t_param=opts.t_param,
        lidar_full_width=opts.lidar_full_width,
    )


_CODE_OPCODES = ("INST", "OBJ", "REDUCE", "NEWOBJ", "NEWOBJ_EX", "BUILD")


def _pickled_code(path: Path) -> str | None:
    """What a plain pickle file would import or call (its first global), None if it is not one.

    ``torch.load`` names the refused global only inside a torch (zip) file; a bare pickle fails
    as an "unsupported operand", like any garbage. Reading the opcodes runs none of them.
    """
    import pickletools

    strings: list[str] = []
    try:
        with path.open("rb") as f:
            for op, arg, _ in pickletools.genops(f):
                if op.name == "GLOBAL":
                    return str(arg).replace(" ", ".")
                if op.name == "STACK_GLOBAL":
                    return ".".join(strings[-2:])
                if op.name in _CODE_OPCODES:
                    return op.name
                if isinstance(arg, str):
                    strings.append(arg)
    except Exception:  # noqa: BLE001 - not a pickle stream: the caller reports an unreadable file
        return None
    return None


def _load_checkpoint(path: Path, trusted: bool) -> dict:
    """torch.load with weights_only (no code execution) unless the caller trusts the file."""
    if not path.is_file():
        raise InputError(f"{path}: checkpoint not found")
    try:
        with warnings.catch_warnings():
            # a bare pickle of another protocol: the refusal below says what it holds
            warnings.filterwarnings("ignore", message="Detected pickle protocol")
            return torch.load(path, map_location="cpu", weights_only=not trusted)
    except pickle.UnpicklingError as e:
        m = re.search(r"(?:Unsupported global: GLOBAL|unsupported GLOBAL) ([\w.]+)", str(e))
        name = m.group(1) if m is not None else _pickled_code(path)
        if name is None:
            raise InputError(
                f"{path}: cannot read checkpoint (not a torch file or truncated)"
            ) from None
        raise InputError(
            f"{path}: checkpoint holds pickled objects that weights_only loading refuses "
            f"({name}); load it with trusted=True only if you trust its origin"
        ) from None
    except Exception as e:  # noqa: BLE001 - truncated / not a torch file
        first = str(e).splitlines()[0][:160] if str(e) else ""
        raise InputError(f"{path}: cannot read checkpoint ({type(e).__name__}: {first})") from None


def network_from_checkpoint(ckpt_path: str | Path, trusted: bool = False,
                            loaded: dict | None = None) -> tuple[TravNet, dict]:
    """Rebuild the network of a Lightning checkpoint: (net in eval mode, hyper_parameters dict).

    The options come from hparams['network'], the weights from the ``net.``-prefixed state_dict.
    ``loaded``: the checkpoint already read by ``_load_checkpoint`` (a caller that also needs its
    other keys, e.g. the grid or the calibration, reads the file once).
    """
    path = Path(ckpt_path)
    ckpt = loaded if loaded is not None else _load_checkpoint(path, trusted)
    if not isinstance(ckpt, dict) or "state_dict" not in ckpt:
        raise InputError(f"{path}: not a Lightning checkpoint (no state_dict)")
    hparams = dict(ckpt.get("hyper_parameters") or {})
    net_kwargs = hparams.get(HPARAMS_KEY)
    if not isinstance(net_kwargs, dict):
        raise InputError(
            f"{path}: hyper_parameters has no '{HPARAMS_KEY}' dict (not a TravTask checkpoint?)"
        )
    state = {
        k[len(STATE_PREFIX) :]: v
        for k, v in ckpt["state_dict"].items()
        if k.startswith(STATE_PREFIX)
    }
    if not state:
        raise InputError(f"{path}: state_dict has no '{STATE_PREFIX}*' keys")
    net_kwargs = dict(net_kwargs)
    # Checkpoints from before these options existed: their state says which network they hold
    # (the decoder's weights exist only with "unet", so older checkpoints load as "bilinear").
    net_kwargs.setdefault("trav_coupling", "trav_to_path" in state)
    net_kwargs.setdefault("decoder", "unet" if any(k.startswith("decoder.") for k in state) else "bilinear")
    has_backbone = any(k.startswith("image_encoder.backbone.") for k in state)
    if net_kwargs.get("image_encoder", "small_cnn") != "small_cnn" and has_backbone:
        # The frozen backbone is inside the checkpoint: no need for the original weights file.
        enc = dict(net_kwargs.get("encoder_kwargs") or {})
        enc["qkv_bias"] = any(k.endswith("attn.q_bias") for k in state)
        net_kwargs.update(encoder_kwargs=enc, load_weights=False)
    try:
        opts = NetworkOptions.from_dict(net_kwargs)
    except InputError as e:
        raise InputError(f"{path}: hparams['{HPARAMS_KEY}'] does not fit build_network ({e})") from None
    net = network_from_options(opts)
    own = net.state_dict()
    if not has_backbone:
        # A checkpoint saved without the frozen backbone: it was just read from the weights file.
        state.update({k: v for k, v in own.items() if k.startswith("image_encoder.backbone.")})
    detail = state_dict_mismatch(own, state)
    if detail:
        raise InputError(f"{path}: checkpoint does not match its network config: {detail}")
    net.load_state_dict(state, strict=True)
    return net.eval(), hparams
